// footfall from C++: one character walks a path; its skinned pose each frame.
#include <cstdio>
#include <vector>

#include "footfall.h"

static bool ok(FfStatus s) {
  if (s != FF_OK) std::fprintf(stderr, "footfall: %s\n", ff_last_error());
  return s == FF_OK;
}

int main(int argc, char** argv) {
  FfDatabase* db = nullptr;
  if (argc < 2 || !ok(ff_database_open(argv[1], /*verify=*/1, &db))) return 1;
  FfDatabaseInfo info{};
  if (!ok(ff_database_info(db, &info))) return 1;
  FfCrowd* crowd = nullptr;
  if (!ok(ff_crowd_new(db, /*settings_json=*/nullptr, /*threads=*/2, /*capacity=*/100, &crowd)))
    return 1;
  ff_database_free(db);  // the crowd keeps what it needs

  const float points[] = {0, 0, 0, 0, 0, 5, 3, 0, 8};  // x, y, z
  FfGoal goal{};
  goal.points = points;
  goal.point_count = 3;
  goal.spline_spacing = 0.1f;
  goal.facing = FF_FACING_PATH;
  goal.speed = 1.3f;
  goal.stop_at_end = 1;
  FfCharacterId id = 0;
  if (!ok(ff_crowd_spawn(crowd, &goal, &id))) return 1;

  // Caller-owned buffers, sized once: nothing is allocated per frame.
  std::vector<float> rotations(4 * info.max_joints), translations(3 * info.max_joints);
  FfGround flat{/*flat_height=*/0.0f, /*raycast=*/nullptr, /*user=*/nullptr};
  for (int frame = 0; frame < 600; frame++) {
    if (!ok(ff_crowd_update(crowd, 1.0f / 60, &flat, FF_BUDGET_MICROSECONDS, 500, nullptr)))
      return 1;
    FfCharacterState state{};
    size_t joints = 0;
    if (!ok(ff_crowd_character(crowd, id, &state))) return 1;  // root position and yaw
    // Per joint, parent-relative: x y z w, x y z (the skeleton's joint order).
    if (!ok(ff_crowd_pose(crowd, id, FF_POSE_LOCAL, rotations.data(), translations.data(),
                          info.max_joints, &joints)))
      return 1;
    if (state.arrived) break;
  }
  FfCharacterState end{};
  if (!ok(ff_crowd_character(crowd, id, &end))) return 1;
  std::printf("arrived %d at (%.2f, %.2f)\n", end.arrived, end.position[0], end.position[2]);
  ff_crowd_free(crowd);
  return end.arrived ? 0 : 1;
}
