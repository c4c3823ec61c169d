// SPDX-License-Identifier: MIT
// The shaped grains' parts of a step (cpp/src/dem/shapes/*.cpp), called by the stages that
// own the step's order (step.cpp lists them). Every one of them returns at once when no
// grain has a shape, so a simulation of spheres computes exactly what it did before.
#pragma once

#include "peclet/core/vec3.h"

namespace peclet::dem {

// The free rotation over dt of a body of principal inverse moments inv_moments (zero for
// a kinematic grain), its stored orientation q (principal frame) and world angular
// velocity w updated (rotation.cpp).
void rotate_rigid_body(Quat& q, Vec3& w, Vec3 inv_moments, float dt);

}  // namespace peclet::dem
