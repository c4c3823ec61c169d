// SPDX-License-Identifier: MIT
// peclet._peclet_mpi: the Transport of a distributed simulation, in C MPI calls.
//
// A separate, optional extension, built only where CMake finds an MPI and mpi4py
// (cpp/cmake/PecletMPI.cmake), so that peclet itself never links MPI. transport(comm)
// takes an mpi4py communicator, duplicates its MPI_Comm (the simulation's messages never
// meet the user's) and hands peclet._peclet.dem.Simulation.attach_transport a capsule
// holding the Transport; the Python object that holds the capsule keeps it alive.
//
// Every call is made by the thread that steps the simulation (its crew's thread 0, the
// caller's), with the GIL released; mpi4py initialises MPI with MPI_THREAD_MULTIPLE by
// default, and this needs MPI_THREAD_FUNNELED. The duplicate communicator's errors abort
// every rank (MPI_ERRORS_ARE_FATAL): a rank whose message failed must not leave the others
// waiting for it.
#include <mpi.h>
#include <mpi4py/mpi4py.h>
#include <pybind11/pybind11.h>

#include <climits>
#include <stdexcept>
#include <string>
#include <vector>

#include "peclet/dem/transport.h"

namespace py = pybind11;
using peclet::dem::Transport;

namespace {

constexpr const char* kTransportCapsule = "peclet.dem.Transport";  // bind_distributed.cpp reads it

int count_of(std::size_t bytes) {
  if (bytes > static_cast<std::size_t>(INT_MAX))
    throw std::length_error("a message of " + std::to_string(bytes) + " bytes exceeds MPI's int count");
  return static_cast<int>(bytes);
}

MPI_Op op_of(Transport::Op op) {
  switch (op) {
    case Transport::Op::kSum: return MPI_SUM;
    case Transport::Op::kMax: return MPI_MAX;
    case Transport::Op::kMin: return MPI_MIN;
  }
  return MPI_OP_NULL;
}

class MpiTransport final : public Transport {
 public:
  explicit MpiTransport(MPI_Comm comm) {
    MPI_Comm_dup(comm, &comm_);
    MPI_Comm_set_errhandler(comm_, MPI_ERRORS_ARE_FATAL);
    MPI_Comm_rank(comm_, &rank_);
    MPI_Comm_size(comm_, &size_);
  }
  ~MpiTransport() override {
    int finalized = 0;
    MPI_Finalized(&finalized);
    if (!finalized) MPI_Comm_free(&comm_);
  }

  int rank() const override { return rank_; }
  int size() const override { return size_; }

  void exchange(const Message* sends, int n_sends, const Message* receives, int n_receives) override {
    requests_.resize(static_cast<size_t>(n_sends + n_receives));
    for (int k = 0; k < n_receives; ++k)
      MPI_Irecv(receives[k].data, count_of(receives[k].bytes), MPI_BYTE, receives[k].peer, receives[k].tag, comm_,
                &requests_[k]);
    for (int k = 0; k < n_sends; ++k)
      MPI_Isend(sends[k].data, count_of(sends[k].bytes), MPI_BYTE, sends[k].peer, sends[k].tag, comm_,
                &requests_[n_receives + k]);
    MPI_Waitall(n_sends + n_receives, requests_.data(), MPI_STATUSES_IGNORE);
  }
  void allreduce(std::int64_t* values, int n, Op op) override {
    MPI_Allreduce(MPI_IN_PLACE, values, n, MPI_INT64_T, op_of(op), comm_);
  }
  void allreduce(float* values, int n, Op op) override {
    if (op == Op::kSum) throw std::invalid_argument("float sums depend on the order: gather and add instead");
    MPI_Allreduce(MPI_IN_PLACE, values, n, MPI_FLOAT, op_of(op), comm_);
  }
  void allgather(const void* mine, std::size_t bytes, void* all) override {
    MPI_Allgather(mine, count_of(bytes), MPI_BYTE, all, count_of(bytes), MPI_BYTE, comm_);
  }
  void allgatherv(const void* mine, std::size_t bytes, std::vector<char>& all,
                  std::vector<std::size_t>& offsets) override {
    std::vector<std::int64_t> sizes(static_cast<size_t>(size_));
    const auto own = static_cast<std::int64_t>(bytes);
    MPI_Allgather(&own, 1, MPI_INT64_T, sizes.data(), 1, MPI_INT64_T, comm_);
    std::vector<int> counts(sizes.size()), displs(sizes.size());
    offsets.assign(sizes.size() + 1, 0);
    for (size_t r = 0; r < sizes.size(); ++r) {
      counts[r] = count_of(static_cast<std::size_t>(sizes[r]));
      displs[r] = count_of(offsets[r]);
      offsets[r + 1] = offsets[r] + static_cast<std::size_t>(sizes[r]);
    }
    all.resize(offsets.back());
    MPI_Allgatherv(mine, count_of(bytes), MPI_BYTE, all.data(), counts.data(), displs.data(), MPI_BYTE, comm_);
  }
  void alltoall(const std::int64_t* counts, std::int64_t* out) override {
    MPI_Alltoall(counts, 1, MPI_INT64_T, out, 1, MPI_INT64_T, comm_);
  }
  void broadcast(void* data, std::size_t bytes, int root) override {
    MPI_Bcast(data, count_of(bytes), MPI_BYTE, root, comm_);
  }
  [[noreturn]] void abort(const char*) override {
    MPI_Abort(comm_, 1);
    throw std::runtime_error("MPI_Abort returned");
  }

 private:
  MPI_Comm comm_ = MPI_COMM_NULL;
  int rank_ = 0, size_ = 1;
  std::vector<MPI_Request> requests_;
};

std::string library_version() {
  char text[MPI_MAX_LIBRARY_VERSION_STRING];
  int length = 0;
  MPI_Get_library_version(text, &length);
  return std::string(text, static_cast<size_t>(length));
}

// The MPI whose mpi.h this module was compiled with.
std::string built_for() {
#if defined(OMPI_MAJOR_VERSION)
  return "Open MPI";
#elif defined(MPICH_VERSION)
  return "MPICH";
#else
  return "";
#endif
}

}  // namespace

PYBIND11_MODULE(_peclet_mpi, m) {
  if (import_mpi4py() < 0) throw py::error_already_set();
  m.doc() = "The MPI transport of peclet.dem.Simulation(capacity, comm=...)";
  m.attr("built_for") = built_for();
  m.def("library_version", &library_version, "The MPI library this process runs (MPI_Get_library_version).");
  m.def(
      "transport",
      [](py::object comm) {
        MPI_Comm* c = PyMPIComm_Get(comm.ptr());
        if (c == nullptr) throw py::error_already_set();
        if (*c == MPI_COMM_NULL) throw std::invalid_argument("the communicator is MPI.COMM_NULL");
        const std::string running = library_version();
        if (!built_for().empty() && running.rfind(built_for(), 0) != 0)
          throw std::runtime_error("peclet._peclet_mpi was built for " + built_for() + ", but this process runs " +
                                   running.substr(0, running.find('\n')) +
                                   ": rebuild peclet with the MPI that mpi4py uses");
        auto* t = new MpiTransport(*c);
        PyObject* capsule = PyCapsule_New(static_cast<Transport*>(t), kTransportCapsule, [](PyObject* cap) {
          delete static_cast<Transport*>(PyCapsule_GetPointer(cap, kTransportCapsule));
        });
        if (capsule == nullptr) {
          delete t;
          throw py::error_already_set();
        }
        return py::reinterpret_steal<py::object>(capsule);
      },
      py::arg("comm"), "A capsule holding a Transport over a duplicate of the mpi4py communicator `comm`.");
}
