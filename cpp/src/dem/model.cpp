// SPDX-License-Identifier: MIT
// The model's walls: compiled from the user's trees, split into parts, placed.
#include "peclet/dem/model.h"

#include <cmath>
#include <utility>

namespace peclet::dem {

std::int32_t Model::add_wall(const std::int32_t* ints, const float* reals, std::int64_t n_nodes, std::int64_t root,
                             bool invert, float restitution, float friction) {
  Wall wall;
  wall.full = geom::CsgProgram::compile(ints, reals, n_nodes, root);  // validates the tree
  wall.node_ints.assign(ints, ints + geom::kNodeInts * n_nodes);
  wall.node_reals.assign(reals, reals + geom::kNodeReals * n_nodes);
  wall.root = root;
  wall.invert = invert;
  wall.restitution = restitution;
  wall.friction = friction;
  const auto id = static_cast<std::int32_t>(walls.size());
  wall.first_part = static_cast<std::int32_t>(parts.size());
  for (auto& part : split_wall(wall, id)) {
    part.placement = ++placements;
    parts.push_back(std::move(part));
  }
  wall.num_parts = static_cast<std::int32_t>(parts.size()) - wall.first_part;
  walls.push_back(std::move(wall));
  return id;
}

void Model::set_wall_transform(std::int32_t id, Vec3 t, Quat rot) {
  Wall& wall = walls[static_cast<size_t>(id)];
  wall.translation = t;
  wall.rotation = rot;
  Transform placement;
  placement.rot = to_matrix(rot);
  placement.t = t;
  wall.full.place(placement);
  for (std::int32_t k = 0; k < wall.num_parts; ++k) {
    WallPart& part = parts[wall.first_part + k];
    part.program.place(placement);
    part.placement = ++placements;
  }
}

float Model::wall_sdf(std::int32_t id, Vec3 p, geom::EvalScratch& es) const {
  const Wall& wall = walls[static_cast<size_t>(id)];
  Vec3 g;
  const float d = wall.full.evaluate(p, &g, INFINITY, es);
  return wall.invert ? -d : d;
}

}  // namespace peclet::dem
