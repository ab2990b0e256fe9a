/* The C ABI driven from C: open a database, spawn characters on paths over an engine ground
 * (a ray-cast callback), update 300 frames under a search budget, and write every frame's
 * character state, local pose, feet and footstep events to a file that tests/c_api.rs
 * compares, byte for byte, with the same run through the Rust API. It also checks the error
 * paths: a missing file, bad settings, a stale id, a short buffer, null pointers.
 *
 * Usage: crowd DATABASE.ffdb OUTPUT.bin    (exit status 0 when every check passed) */

#define _POSIX_C_SOURCE 199309L

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "footfall.h"

#define CHARACTERS 4
#define FRAMES 300
#define MAX_JOINTS 128
#define MAX_LEGS 8
#define MAX_EVENTS 64
#define BLOCKS_PER_FRAME 4000

static int failures = 0;

#define CHECK(cond, ...)                                   \
  do {                                                     \
    if (!(cond)) {                                         \
      fprintf(stderr, "crowd.c:%d: check failed: ", __LINE__); \
      fprintf(stderr, __VA_ARGS__);                        \
      fprintf(stderr, " (last error: %s)\n", ff_last_error()); \
      failures++;                                          \
    }                                                      \
  } while (0)

/* The engine's ground: a ramp rising 5 cm per metre along +X. Thread-safe: no state. */
static uint8_t ramp(void *user, float x, float z, float from, FfHit *hit) {
  (void)user;
  (void)z;
  float height = 0.05f * x;
  if (!(height <= from)) return 0;
  hit->height = height;
  hit->normal[0] = -0.05f;
  hit->normal[1] = 1.0f;
  hit->normal[2] = 0.0f;
  return 1;
}

/* A ground that calls back into the crowd it serves: the call must answer FF_BUSY. */
static FfCrowd *busy_crowd = NULL;
static int busy_status = -1;
static uint8_t reentrant(void *user, float x, float z, float from, FfHit *hit) {
  (void)user;
  if (busy_status < 0) busy_status = (int)ff_crowd_remove(busy_crowd, 999);
  return ramp(NULL, x, z, from, hit);
}

static double now_ms(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return t.tv_sec * 1e3 + t.tv_nsec / 1e6;
}

static int by_value(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

int main(int argc, char **argv) {
  if (argc != 3) {
    fprintf(stderr, "usage: %s DATABASE.ffdb OUTPUT.bin\n", argv[0]);
    return 2;
  }
  printf("footfall %s\n", ff_version());
  CHECK(ff_abi_version() == FF_ABI_VERSION, "the header and the library agree");

  /* Errors are answers: a status and a message. */
  FfDatabase *missing = NULL;
  CHECK(ff_database_open("no/such/file.ffdb", 1, &missing) == FF_IO, "a missing file is FF_IO");
  CHECK(missing == NULL && strlen(ff_last_error()) > 0, "no handle and a message");
  CHECK(ff_database_open(NULL, 1, &missing) == FF_INVALID_ARGUMENT, "a null path");

  FfDatabase *db = NULL;
  FfStatus s = ff_database_open(argv[1], 1, &db);
  CHECK(s == FF_OK && db != NULL, "open %s: status %d", argv[1], (int)s);
  if (!db) return 1;
  CHECK(strlen(ff_last_error()) == 0, "a call that succeeded clears the message");
  FfDatabaseInfo info;
  CHECK(ff_database_info(db, &info) == FF_OK, "info");
  CHECK(info.legs == 2 && info.max_joints > 0 && info.max_joints <= MAX_JOINTS && info.frames > 0,
        "a biped database: legs %u, joints %u", info.legs, info.max_joints);

  /* The skeleton a skinned mesh binds to: parents, rest offsets and names. */
  int32_t parents[MAX_JOINTS];
  float offsets[3 * MAX_JOINTS];
  size_t joints = 0;
  CHECK(ff_database_skeleton(db, 0, parents, offsets, 0, &joints) == FF_BUFFER_TOO_SMALL &&
            joints > 0,
        "a short buffer says how much it needs");
  CHECK(ff_database_skeleton(db, 0, parents, offsets, MAX_JOINTS, &joints) == FF_OK, "skeleton");
  CHECK(parents[0] == -1, "joint 0 is a root");
  char name[64];
  size_t length = 0;
  CHECK(ff_database_joint_name(db, 0, 0, name, sizeof name, &length) == FF_OK && length > 0 &&
            strlen(name) == length,
        "joint name");
  CHECK(ff_database_skeleton(db, 9999, parents, offsets, MAX_JOINTS, &joints) ==
            FF_INVALID_ARGUMENT,
        "a skeleton out of range");

  /* The same database from memory (an engine's pak file). */
  FILE *in = fopen(argv[1], "rb");
  CHECK(in != NULL, "read %s", argv[1]);
  if (in) {
    fseek(in, 0, SEEK_END);
    long size = ftell(in);
    fseek(in, 0, SEEK_SET);
    unsigned char *bytes = malloc((size_t)size);
    CHECK(bytes && fread(bytes, 1, (size_t)size, in) == (size_t)size, "read the bytes");
    fclose(in);
    FfDatabase *mem = NULL;
    FfDatabaseInfo mem_info;
    CHECK(ff_database_open_memory(bytes, (size_t)size, 1, &mem) == FF_OK, "open from memory");
    CHECK(mem && ff_database_info(mem, &mem_info) == FF_OK && mem_info.frames == info.frames,
          "the same frames from memory");
    free(bytes); /* copied: the handle does not need the bytes */
    ff_database_free(mem);
    unsigned char junk[64] = {0};
    CHECK(ff_database_open_memory(junk, sizeof junk, 1, &mem) == FF_INVALID_DATABASE,
          "junk bytes are not a database");
  }

  FfCrowd *bad = NULL;
  CHECK(ff_crowd_new(db, "{\"min_speed_scale\": 2, \"max_speed_scale\": 1}", 1, 4, &bad) ==
            FF_INVALID_ARGUMENT && bad == NULL,
        "settings out of range are refused");
  CHECK(ff_crowd_new(db, "{\"no_such_field\": 1}", 1, 4, &bad) == FF_INVALID_ARGUMENT,
        "an unknown settings field is refused");

  FfCrowd *crowd = NULL;
  CHECK(ff_crowd_new(db, "{\"search_interval\": 0.25}", 1, CHARACTERS, &crowd) == FF_OK, "crowd");
  if (!crowd) return 1;
  /* The crowd keeps what it needs: the database handle may go first. */
  ff_database_free(db);

  FfCharacterId ids[CHARACTERS];
  for (int i = 0; i < CHARACTERS; i++) {
    float x = 2.0f * (float)i;
    float points[9] = {x, 0, 0, x + 1.5f, 0, 4, x - 1.0f, 0, 7};
    FfGoal goal = {0};
    goal.points = points;
    goal.point_count = 3;
    goal.spline_spacing = (i % 2) ? 0.1f : 0.0f;
    goal.facing = (i == 3) ? FF_FACING_TARGET : FF_FACING_PATH;
    goal.facing_target[0] = 10.0f;
    goal.facing_target[2] = 4.0f;
    goal.speed = 1.0f + 0.2f * (float)i;
    goal.stop_at_end = 1;
    CHECK(ff_crowd_spawn(crowd, &goal, &ids[i]) == FF_OK, "spawn %d", i);
  }
  float nan_points[6] = {0, 0, 0, NAN, 0, 1};
  FfGoal nan_goal = {0};
  nan_goal.points = nan_points;
  nan_goal.point_count = 2;
  nan_goal.speed = 1.0f;
  FfCharacterId unused;
  CHECK(ff_crowd_spawn(crowd, &nan_goal, &unused) == FF_INVALID_ARGUMENT, "a NaN path point");
  CHECK(ff_crowd_remove(crowd, 999) == FF_UNKNOWN_CHARACTER, "a stale id is an answer");
  CHECK(ff_crowd_spawn(crowd, NULL, &unused) == FF_INVALID_ARGUMENT, "a null goal");
  CHECK(ff_crowd_update(NULL, 0.016f, NULL, FF_BUDGET_UNLIMITED, 0, NULL) == FF_INVALID_ARGUMENT,
        "a null crowd");

  FILE *out = fopen(argv[2], "wb");
  CHECK(out != NULL, "open %s", argv[2]);
  if (!out) return 1;
  FfGround ground = {0.0f, ramp, NULL};
  static float rotations[4 * MAX_JOINTS], translations[3 * MAX_JOINTS];
  FfFoot feet[MAX_LEGS];
  FfFootstepEvent events[MAX_EVENTS];
  double times[FRAMES];
  size_t footsteps = 0;
  for (int frame = 0; frame < FRAMES; frame++) {
    FfFrameStats stats;
    double t0 = now_ms();
    s = ff_crowd_update(crowd, 1.0f / 60.0f, &ground, FF_BUDGET_BLOCKS, BLOCKS_PER_FRAME, &stats);
    times[frame] = now_ms() - t0;
    CHECK(s == FF_OK && stats.characters == CHARACTERS, "update %d", frame);
    for (int i = 0; i < CHARACTERS; i++) {
      FfCharacterState c;
      CHECK(ff_crowd_character(crowd, ids[i], &c) == FF_OK, "character");
      fwrite(c.position, sizeof(float), 3, out);
      fwrite(&c.yaw, sizeof(float), 1, out);
      fwrite(&c.frame, sizeof(uint32_t), 1, out);
      size_t n = 0;
      CHECK(ff_crowd_pose(crowd, ids[i], FF_POSE_LOCAL, rotations, translations, MAX_JOINTS, &n) ==
                    FF_OK &&
                n == c.joints,
            "pose");
      fwrite(rotations, sizeof(float), 4 * n, out);
      fwrite(translations, sizeof(float), 3 * n, out);
      size_t legs = 0;
      CHECK(ff_crowd_feet(crowd, ids[i], feet, MAX_LEGS, &legs) == FF_OK && legs == 2, "feet");
      for (size_t l = 0; l < legs; l++) {
        fwrite(feet[l].footbase, sizeof(float), 3, out);
        fwrite(feet[l].heel, sizeof(float), 3, out);
        fwrite(feet[l].toe, sizeof(float), 3, out);
        fwrite(&feet[l].planted, 1, 1, out);
      }
    }
    size_t count = 0;
    CHECK(ff_crowd_events(crowd, events, MAX_EVENTS, &count) == FF_OK, "events");
    footsteps += count;
    for (size_t e = 0; e < count; e++) {
      fwrite(&events[e].character, sizeof(uint32_t), 1, out);
      fwrite(&events[e].foot, sizeof(uint32_t), 1, out);
      fwrite(events[e].landed, sizeof(float), 3, out);
    }
  }
  fclose(out);

  /* A ground callback that calls into its own crowd gets FF_BUSY, and the update goes on. */
  busy_crowd = crowd;
  FfGround busy_ground = {0.0f, reentrant, NULL};
  CHECK(ff_crowd_update(crowd, 1.0f / 60.0f, &busy_ground, FF_BUDGET_UNLIMITED, 0, NULL) == FF_OK,
        "the update with a re-entrant ground");
  CHECK(busy_status == FF_BUSY, "re-entry answered %d", busy_status);

  /* A short pose buffer says how many joints it needs and writes nothing else. */
  size_t needed = 0;
  CHECK(ff_crowd_pose(crowd, ids[0], FF_POSE_MODEL, rotations, translations, 1, &needed) ==
                FF_BUFFER_TOO_SMALL &&
            needed > 1,
        "a short pose buffer");
  CHECK(ff_crowd_remove(crowd, ids[0]) == FF_OK, "remove");
  FfCharacterState gone;
  CHECK(ff_crowd_character(crowd, ids[0], &gone) == FF_UNKNOWN_CHARACTER, "a removed id");
  ff_crowd_free(crowd);

  qsort(times, FRAMES, sizeof(double), by_value);
  printf("%d characters, %d frames: %zu footsteps; update median %.3f ms, max %.3f ms\n",
         CHARACTERS, FRAMES, footsteps, times[FRAMES / 2], times[FRAMES - 1]);
  CHECK(footsteps >= 4 * CHARACTERS, "the characters walked (%zu footsteps)", footsteps);
  if (failures) fprintf(stderr, "%d checks failed\n", failures);
  return failures ? 1 : 0;
}
