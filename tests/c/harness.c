/*
 * Headless C harness for the vrparity C ABI. Uses only include/vrparity.h and
 * the cdylib; built and run by tests/c_harness.rs (`cargo test --test c_harness`).
 *
 * It simulates a rig whose true pose differs from what VR tracking believes by
 * a random yaw and translation, computes the exact marker poses a camera would
 * report, calibrates through the ABI and compares with the truth. Then it
 * checks the error paths: NULL pointers, NaN, non-unit quaternions, busy
 * states and last-error truncation. Given a raw RGBA frame (see
 * tests/c_harness.rs) it feeds it bottom-up and prints the detections.
 */
#undef NDEBUG
#include <assert.h>
#include <math.h>
#include <pthread.h>
#include <sched.h>
#include <stdatomic.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "vrparity.h"

/* The header's layout must be the one the Rust side asserts. */
_Static_assert(sizeof(VrpVec3) == 12, "VrpVec3 layout");
_Static_assert(sizeof(VrpQuat) == 16 && offsetof(VrpQuat, w) == 12, "VrpQuat layout");
_Static_assert(sizeof(VrpPose) == 28 && offsetof(VrpPose, rotation) == 12, "VrpPose layout");
_Static_assert(sizeof(VrpCvPose) == 48 && offsetof(VrpCvPose, tvec) == 24, "VrpCvPose layout");
_Static_assert(sizeof(VrpConfig) == 80 && offsetof(VrpConfig, method) == 72, "VrpConfig layout");
_Static_assert(sizeof(VrpStatusInfo) == 32 && offsetof(VrpStatusInfo, state) == 24,
               "VrpStatusInfo layout");
_Static_assert(sizeof(VrpResult) == 136 && offsetof(VrpResult, world_from_rig) == 8 &&
                   offsetof(VrpResult, warnings) == 88 && offsetof(VrpResult, level_angle_deg) == 92 &&
                   offsetof(VrpResult, levelled_with_gravity) == 104 &&
                   offsetof(VrpResult, has_std_errors) == 112 && offsetof(VrpResult, position_dof) == 128,
               "VrpResult layout");
_Static_assert(sizeof(VrpSessionSettings) == 80 && offsetof(VrpSessionSettings, timeout_us) == 48 &&
                   offsetof(VrpSessionSettings, min_samples) == 64 &&
                   offsetof(VrpSessionSettings, level_with_gravity) == 72,
               "VrpSessionSettings layout");
_Static_assert(sizeof(VrpAccelSample) == 32 && offsetof(VrpAccelSample, x) == 8, "VrpAccelSample layout");
_Static_assert(sizeof(VrpRejectionCounts) == 72, "VrpRejectionCounts layout");
_Static_assert(sizeof(VrpStatusDetails) == 112 && offsetof(VrpStatusDetails, failure_reason) == 84 &&
                   offsetof(VrpStatusDetails, hint) == 88 && offsetof(VrpStatusDetails, finish_reason) == 96,
               "VrpStatusDetails layout");
_Static_assert(sizeof(VrpFailureReason) == 4, "VrpFailureReason is 32-bit");
_Static_assert(sizeof(VrpRecordStats) == 64 && offsetof(VrpRecordStats, frames_pending) == 56,
               "VrpRecordStats layout");
_Static_assert(sizeof(VrpStatus) == 4, "VrpStatus is 32-bit");
_Static_assert(sizeof(VrpCameraConfig) == 88 && offsetof(VrpCameraConfig, dictionary) == 80,
               "VrpCameraConfig layout");
_Static_assert(sizeof(VrpDetection) == 112 && offsetof(VrpDetection, camera_from_marker) == 72,
               "VrpDetection layout");
_Static_assert(sizeof(VrpFrameStats) == 48 && offsetof(VrpFrameStats, last_worker_status) == 44,
               "VrpFrameStats layout");
_Static_assert(sizeof(VrpWatchStatus) == 120 && offsetof(VrpWatchStatus, detected_at_us) == 24 &&
                   offsetof(VrpWatchStatus, state) == 40 && offsetof(VrpWatchStatus, kind) == 48 &&
                   offsetof(VrpWatchStatus, residual_mm) == 60 && offsetof(VrpWatchStatus, offset_mm) == 76 &&
                   offsetof(VrpWatchStatus, recalibrate) == 104 &&
                   offsetof(VrpWatchStatus, learn_frames_needed) == 116,
               "VrpWatchStatus layout");
_Static_assert(sizeof(VrpWatchState) == 4 && sizeof(VrpDriftKind) == 4, "watch enums are 32-bit");

static const double PI = 3.14159265358979323846;

static void print_last_error(VrpContext *ctx) {
    char buf[512];
    if (ctx && vrp_last_error(ctx, buf, sizeof buf, NULL) == VRP_STATUS_OK) {
        fprintf(stderr, "  last error: %s\n", buf);
    }
}

/* Checks a status; on mismatch names both and prints the last error. */
#define EXPECT(ctx, call, expected)                                                  \
    do {                                                                             \
        VrpStatus got_ = (call);                                                     \
        if (got_ != (expected)) {                                                    \
            fprintf(stderr, "%s:%d: %s returned %s, expected %s\n", __FILE__,        \
                    __LINE__, #call, vrp_status_name(got_), vrp_status_name(expected)); \
            print_last_error(ctx);                                                   \
            assert(got_ == (expected));                                              \
        }                                                                            \
    } while (0)

#define OK(ctx, call) EXPECT(ctx, call, VRP_STATUS_OK)

/* ---- small double-precision pose algebra (Unity: Hamilton quaternions) ---- */

typedef struct { double x, y, z, w; } Quat;
typedef struct { double x, y, z; } Vec3;
typedef struct { Vec3 p; Quat q; } Pose;

static Quat quat_mul(Quat a, Quat b) {
    Quat r = {
        a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
        a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x,
        a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w,
        a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z,
    };
    return r;
}

static Quat quat_conj(Quat q) {
    Quat r = {-q.x, -q.y, -q.z, q.w};
    return r;
}

static Quat quat_axis_angle(double ax, double ay, double az, double angle) {
    double n = sqrt(ax * ax + ay * ay + az * az);
    double s = sin(angle / 2) / n;
    Quat r = {ax * s, ay * s, az * s, cos(angle / 2)};
    return r;
}

static Vec3 quat_rotate(Quat q, Vec3 v) {
    Quat pv = {v.x, v.y, v.z, 0};
    Quat r = quat_mul(quat_mul(q, pv), quat_conj(q));
    Vec3 o = {r.x, r.y, r.z};
    return o;
}

static Pose pose_mul(Pose a, Pose b) {
    Vec3 t = quat_rotate(a.q, b.p);
    Pose r = {{a.p.x + t.x, a.p.y + t.y, a.p.z + t.z}, quat_mul(a.q, b.q)};
    return r;
}

static Pose pose_inv(Pose a) {
    Quat qi = quat_conj(a.q);
    Vec3 t = quat_rotate(qi, a.p);
    Pose r = {{-t.x, -t.y, -t.z}, qi};
    return r;
}

static Pose pose_make(double px, double py, double pz, Quat q) {
    Pose r = {{px, py, pz}, q};
    return r;
}

static VrpPose to_vrp(Pose a) {
    VrpPose r = {{(float)a.p.x, (float)a.p.y, (float)a.p.z},
                 {(float)a.q.x, (float)a.q.y, (float)a.q.z, (float)a.q.w}};
    return r;
}

static Pose from_vrp(VrpPose a) {
    Pose r = {{a.position.x, a.position.y, a.position.z},
              {a.rotation.x, a.rotation.y, a.rotation.z, a.rotation.w}};
    return r;
}

/* Angle between two rotations in degrees, precise near zero. */
static double angle_deg(Quat a, Quat b) {
    Quat d = quat_mul(quat_conj(a), b);
    double v = sqrt(d.x * d.x + d.y * d.y + d.z * d.z);
    return 2 * atan2(v, fabs(d.w)) * 180 / PI;
}

static double distance(Vec3 a, Vec3 b) {
    return sqrt((a.x - b.x) * (a.x - b.x) + (a.y - b.y) * (a.y - b.y) +
                (a.z - b.z) * (a.z - b.z));
}

/* Unity camera_from_marker -> OpenCV rvec/tvec (DESIGN section 1):
 * R_cv = S_y R_unity S_z, t_cv = S_y t_unity, then the Rodrigues vector. */
static VrpCvPose to_opencv(Pose a) {
    Quat q = a.q;
    double m[3][3] = {
        {1 - 2 * (q.y * q.y + q.z * q.z), 2 * (q.x * q.y - q.z * q.w), 2 * (q.x * q.z + q.y * q.w)},
        {2 * (q.x * q.y + q.z * q.w), 1 - 2 * (q.x * q.x + q.z * q.z), 2 * (q.y * q.z - q.x * q.w)},
        {2 * (q.x * q.z - q.y * q.w), 2 * (q.y * q.z + q.x * q.w), 1 - 2 * (q.x * q.x + q.y * q.y)},
    };
    double sy[3] = {1, -1, 1}, sz[3] = {1, 1, -1}, r[3][3];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) r[i][j] = sy[i] * m[i][j] * sz[j];
    /* Matrix -> quaternion (Shepperd, largest-diagonal branch) -> axis * angle. */
    double tr = r[0][0] + r[1][1] + r[2][2], w, x, y, z;
    if (tr > 0) {
        double s = sqrt(tr + 1) * 2;
        w = s / 4; x = (r[2][1] - r[1][2]) / s; y = (r[0][2] - r[2][0]) / s; z = (r[1][0] - r[0][1]) / s;
    } else if (r[0][0] > r[1][1] && r[0][0] > r[2][2]) {
        double s = sqrt(1 + r[0][0] - r[1][1] - r[2][2]) * 2;
        w = (r[2][1] - r[1][2]) / s; x = s / 4; y = (r[0][1] + r[1][0]) / s; z = (r[0][2] + r[2][0]) / s;
    } else if (r[1][1] > r[2][2]) {
        double s = sqrt(1 + r[1][1] - r[0][0] - r[2][2]) * 2;
        w = (r[0][2] - r[2][0]) / s; x = (r[0][1] + r[1][0]) / s; y = s / 4; z = (r[1][2] + r[2][1]) / s;
    } else {
        double s = sqrt(1 + r[2][2] - r[0][0] - r[1][1]) * 2;
        w = (r[1][0] - r[0][1]) / s; x = (r[0][2] + r[2][0]) / s; y = (r[1][2] + r[2][1]) / s; z = s / 4;
    }
    if (w < 0) { w = -w; x = -x; y = -y; z = -z; }
    double v = sqrt(x * x + y * y + z * z), angle = 2 * atan2(v, w);
    double k = v > 1e-12 ? angle / v : 2.0;
    VrpCvPose cv = {{x * k, y * k, z * k}, {a.p.x, -a.p.y, a.p.z}};
    return cv;
}

/* Deterministic PRNG (xorshift64*), so a failure reproduces. */
static uint64_t rng_state = 0x9E3779B97F4A7C15ull;
static double uniform(double lo, double hi) {
    rng_state ^= rng_state >> 12;
    rng_state ^= rng_state << 25;
    rng_state ^= rng_state >> 27;
    uint64_t r = rng_state * 0x2545F4914F6CDD1Dull;
    return lo + (hi - lo) * (double)(r >> 11) / 9007199254740992.0;
}

/* ---- the simulated rig ---- */

typedef struct {
    Pose world_from_table_marker;
    Pose center_eye_from_head_marker;
    Pose world_from_camera;
    Pose world_from_rig_true;    /* where the rig must be for real and virtual to coincide */
    Pose world_from_rig_tracked; /* where the game currently has it */
} Scene;

static Scene make_scene(void) {
    Scene s;
    s.world_from_table_marker =
        pose_make(0.4, 0.75, 1.1, quat_axis_angle(0.3, 1, 0.1, uniform(-PI, PI)));
    s.center_eye_from_head_marker = pose_make(0, 0.03, 0.07, quat_axis_angle(0, 1, 0, PI));
    /* Camera about 2 m in front, looking back at the rig, pitched down a little. */
    s.world_from_camera = pose_make(0.2, 1.4, 2.6,
                                    quat_mul(quat_axis_angle(0, 1, 0, PI),
                                             quat_axis_angle(1, 0, 0, 0.2)));
    s.world_from_rig_true = pose_make(uniform(-1, 1), 0, uniform(-1, 1),
                                      quat_axis_angle(0, 1, 0, uniform(-PI, PI)));
    s.world_from_rig_tracked = pose_make(uniform(-0.5, 0.5), 0, uniform(-0.5, 0.5),
                                         quat_axis_angle(0, 1, 0, uniform(-PI, PI)));
    return s;
}

/* A head pose in the rig: moving around, yawed, pitched (up to 20 degrees) and rolled. */
static Pose head_pose(void) {
    Quat q = quat_mul(quat_axis_angle(0, 1, 0, uniform(-0.6, 0.6)),
                      quat_mul(quat_axis_angle(1, 0, 0, uniform(-0.35, 0.35)),
                               quat_axis_angle(0, 0, 1, uniform(-0.1, 0.1))));
    return pose_make(uniform(-0.3, 0.3), uniform(1.5, 1.7), uniform(-0.3, 0.3), q);
}

typedef struct {
    VrpPose rig_from_center_eye;
    Pose camera_from_table_marker, camera_from_head_marker;
} Sample;

static Sample make_sample(const Scene *s) {
    Sample out;
    Pose rig_from_center_eye = head_pose();
    Pose world_from_real_head_marker = pose_mul(
        pose_mul(s->world_from_rig_true, rig_from_center_eye), s->center_eye_from_head_marker);
    Pose camera_from_world = pose_inv(s->world_from_camera);
    out.rig_from_center_eye = to_vrp(rig_from_center_eye);
    out.camera_from_table_marker = pose_mul(camera_from_world, s->world_from_table_marker);
    out.camera_from_head_marker = pose_mul(camera_from_world, world_from_real_head_marker);
    return out;
}

static void configure(VrpContext *ctx, const Scene *s, uint32_t samples) {
    VrpConfig c;
    OK(ctx, vrp_config_default(&c));
    c.table_marker_id = 3;
    c.head_marker_id = 7;
    c.table_marker_size_m = 0.15f;
    c.head_marker_size_m = 0.08f;
    c.world_from_table_marker = to_vrp(s->world_from_table_marker);
    c.center_eye_from_head_marker = to_vrp(s->center_eye_from_head_marker);
    c.method = VRP_METHOD_WORLD_YAW;
    c.sample_count = samples;
    OK(ctx, vrp_set_config(ctx, &c));
    VrpConfig back;
    OK(ctx, vrp_get_config(ctx, &back));
    assert(back.table_marker_id == 3 && back.head_marker_id == 7);
    assert(back.sample_count == samples && back.method == VRP_METHOD_WORLD_YAW);
    assert(fabs(back.world_from_table_marker.position.y - c.world_from_table_marker.position.y) < 1e-6);
}

/* Feeds `count` samples; each holds the head still around its observation
 * (VR poses 10 ms before, at and after) and moves between samples. */
static void feed_samples(VrpContext *ctx, const Scene *s, int count, int64_t *t, int opencv) {
    VrpPose rig = to_vrp(s->world_from_rig_tracked);
    for (int i = 0; i < count; i++) {
        Sample smp = make_sample(s);
        *t += 200000;
        for (int k = -1; k <= 1; k++) {
            OK(ctx, vrp_feed_vr_pose(ctx, *t + k * 10000, &rig, &smp.rig_from_center_eye));
        }
        if (opencv) {
            VrpCvPose table = to_opencv(smp.camera_from_table_marker);
            VrpCvPose head = to_opencv(smp.camera_from_head_marker);
            OK(ctx, vrp_feed_observation_opencv(ctx, *t, &table, &head));
        } else {
            VrpPose table = to_vrp(smp.camera_from_table_marker);
            VrpPose head = to_vrp(smp.camera_from_head_marker);
            OK(ctx, vrp_feed_observation(ctx, *t, &table, &head));
        }
    }
}

static void check_against_truth(const Scene *s, VrpPose got, const char *what) {
    Pose g = from_vrp(got);
    double dp = distance(g.p, s->world_from_rig_true.p);
    double da = angle_deg(g.q, s->world_from_rig_true.q);
    printf("  %s: position error %.3g m, rotation error %.3g deg\n", what, dp, da);
    assert(dp < 1e-4);
    assert(da < 1e-3);
}

static void test_calibration(void) {
    const uint32_t samples = 16; /* converges at 10 (exact data, convergence.min_samples) */
    Scene s = make_scene();
    VrpContext *ctx = NULL;
    OK(NULL, vrp_context_create(&ctx));
    assert(ctx != NULL);
    configure(ctx, &s, samples);

    VrpPose pose;
    uint64_t generation = 99;
    VrpResult result;
    EXPECT(ctx, vrp_get_transform(ctx, &pose, &generation), VRP_STATUS_NO_RESULT);
    assert(generation == 99);
    EXPECT(ctx, vrp_calibration_result(ctx, &result), VRP_STATUS_NO_RESULT);

    VrpStatusInfo st;
    OK(ctx, vrp_calibration_status(ctx, &st));
    assert(st.state == VRP_SESSION_STATE_IDLE && st.samples_collected == 0);
    assert(st.samples_required == samples);

    int64_t t = vrp_clock_us();
    OK(ctx, vrp_calibration_begin(ctx));
    EXPECT(ctx, vrp_calibration_begin(ctx), VRP_STATUS_BUSY);
    VrpConfig c;
    OK(ctx, vrp_get_config(ctx, &c));
    EXPECT(ctx, vrp_set_config(ctx, &c), VRP_STATUS_BUSY);

    /* An observation before any VR pose waits for one, then cannot be paired
     * (it is before the first VR pose). */
    {
        Sample smp = make_sample(&s);
        VrpPose table = to_vrp(smp.camera_from_table_marker);
        VrpPose head = to_vrp(smp.camera_from_head_marker);
        OK(ctx, vrp_feed_observation(ctx, t, &table, &head));
        OK(ctx, vrp_calibration_status(ctx, &st));
        assert(st.samples_collected == 0 && st.observations_received == 1);
    }

    feed_samples(ctx, &s, (int)samples / 2, &t, 0);
    OK(ctx, vrp_calibration_status(ctx, &st));
    assert(st.samples_without_vr_pose == 1);
    assert(st.state == VRP_SESSION_STATE_COLLECTING);
    assert(st.samples_collected == samples / 2);
    assert(st.progress > 0.f && st.progress < 1.f);
    EXPECT(ctx, vrp_get_transform(ctx, &pose, &generation), VRP_STATUS_NO_RESULT);

    feed_samples(ctx, &s, (int)samples - (int)samples / 2, &t, 0);
    OK(ctx, vrp_calibration_status(ctx, &st));
    assert(st.state == VRP_SESSION_STATE_CONVERGED);
    assert(st.progress == 1.f);
    assert(st.observations_received == samples + 1);

    OK(ctx, vrp_get_transform(ctx, &pose, &generation));
    assert(generation == 1);
    check_against_truth(&s, pose, "unity convention");
    OK(ctx, vrp_calibration_result(ctx, &result));
    assert(result.generation == 1 && result.method == VRP_METHOD_WORLD_YAW);
    assert(memcmp(&result.world_from_rig, &pose, sizeof pose) == 0);
    assert(result.samples_used > 0 && result.samples_used <= samples);
    /* Converged means the targets were met: standard errors exist, and the
     * 95 % interval is wider than one standard error. */
    assert(result.has_std_errors == 1 && (result.warnings & VRP_WARNING_PRECISION_NOT_REACHED) == 0);
    assert(result.yaw_ci95_deg >= result.yaw_std_error_deg && result.yaw_dof >= 1.f);
    char failure[64];
    size_t needed = 0;
    OK(ctx, vrp_calibration_failure(ctx, failure, sizeof failure, &needed));
    assert(needed == 1 && failure[0] == '\0');

    /* No accelerometer readings: the level was not checked. */
    assert(result.has_level_check == 0 && result.level_readings == 0);
    assert((result.warnings & VRP_WARNING_TABLE_MARKER_TILTED) == 0);

    /* Recalibrate from OpenCV rvec/tvec: same truth, next generation. With
     * the camera's true gravity fed (OpenCV camera axes: +Y down), the level
     * checks at 0 and levelling with gravity changes nothing. */
    {
        Vec3 up_unity = quat_rotate(quat_conj(s.world_from_camera.q), (Vec3){0, 1, 0});
        VrpAccelSample readings[100];
        for (int i = 0; i < 100; i++) {
            readings[i].timestamp_us = t + i * 40000;
            readings[i].x = 9.80665 * up_unity.x;
            readings[i].y = -9.80665 * up_unity.y;
            readings[i].z = 9.80665 * up_unity.z;
        }
        OK(ctx, vrp_feed_accel(ctx, readings, 100));
        VrpSessionSettings settings;
        OK(ctx, vrp_get_session_settings(ctx, &settings));
        assert(settings.level_with_gravity == 0);
        settings.level_with_gravity = 1;
        OK(ctx, vrp_set_session_settings(ctx, &settings));
    }
    OK(ctx, vrp_calibration_begin(ctx));
    feed_samples(ctx, &s, (int)samples, &t, 1);
    OK(ctx, vrp_get_transform(ctx, &pose, &generation));
    assert(generation == 2);
    check_against_truth(&s, pose, "opencv convention, levelled with gravity");
    OK(ctx, vrp_calibration_result(ctx, &result));
    printf("  level check %.4f deg from %u readings\n", result.level_angle_deg, result.level_readings);
    assert(result.has_level_check == 1 && result.levelled_with_gravity == 1);
    assert(result.level_readings > 0 && result.level_angle_deg < 1e-3f);
    assert((result.warnings & VRP_WARNING_TABLE_MARKER_TILTED) == 0);

    /* Cancel keeps the published transform. */
    OK(ctx, vrp_calibration_begin(ctx));
    feed_samples(ctx, &s, 3, &t, 0);
    OK(ctx, vrp_calibration_cancel(ctx));
    OK(ctx, vrp_calibration_status(ctx, &st));
    assert(st.state == VRP_SESSION_STATE_CANCELLED);
    OK(ctx, vrp_get_transform(ctx, &pose, &generation));
    assert(generation == 2);

    vrp_context_destroy(ctx);
    printf("ok calibration\n");
}

/* A table marker configured upside down (a half turn about X) makes the
 * correction a half turn about a horizontal axis: its yaw is undefined and the
 * calibration must fail cleanly, reporting why. */
static void test_calibration_failure(void) {
    Scene s = make_scene();
    s.world_from_table_marker.q = quat_axis_angle(0, 1, 0, 0);
    s.world_from_rig_tracked = s.world_from_rig_true;
    VrpContext *ctx = NULL;
    OK(NULL, vrp_context_create(&ctx));
    configure(ctx, &s, 5);
    VrpConfig c;
    OK(ctx, vrp_get_config(ctx, &c));
    VrpQuat flipped = {1, 0, 0, 0};
    c.world_from_table_marker.rotation = flipped;
    OK(ctx, vrp_set_config(ctx, &c));

    int64_t t = 1000000;
    OK(ctx, vrp_calibration_begin(ctx));
    feed_samples(ctx, &s, 4, &t, 0);
    /* The fifth sample completes (and fails) the calibration. */
    Sample smp = make_sample(&s);
    VrpPose rig = to_vrp(s.world_from_rig_tracked);
    VrpPose table = to_vrp(smp.camera_from_table_marker);
    VrpPose head = to_vrp(smp.camera_from_head_marker);
    t += 200000;
    OK(ctx, vrp_feed_vr_pose(ctx, t, &rig, &smp.rig_from_center_eye));
    EXPECT(ctx, vrp_feed_observation(ctx, t, &table, &head), VRP_STATUS_CALIBRATION_FAILED);

    VrpStatusInfo st;
    OK(ctx, vrp_calibration_status(ctx, &st));
    assert(st.state == VRP_SESSION_STATE_FAILED);
    char why[256], err[256];
    size_t needed = 0;
    OK(ctx, vrp_calibration_failure(ctx, why, sizeof why, &needed));
    assert(needed > 1 && strlen(why) == needed - 1);
    OK(ctx, vrp_last_error(ctx, err, sizeof err, NULL));
    assert(strstr(err, why) != NULL); /* the failing call reported the same reason */
    printf("  failure reported: %s\n", why);
    VrpPose pose;
    uint64_t generation;
    EXPECT(ctx, vrp_get_transform(ctx, &pose, &generation), VRP_STATUS_NO_RESULT);

    /* VR timestamps must not go backwards. */
    EXPECT(ctx, vrp_feed_vr_pose(ctx, t - 1, &rig, &smp.rig_from_center_eye),
           VRP_STATUS_INVALID_ARGUMENT);

    vrp_context_destroy(ctx);
    printf("ok calibration failure\n");
}

/* One thread reads the transform every "frame" while the main thread runs
 * several calibrations with different truths: every pose read must be the
 * whole pose of the generation read with it, never a mix. */
enum { ROUNDS = 4 };
static Pose round_truth[ROUNDS];
static atomic_int reader_stop;

typedef struct {
    VrpContext *ctx;
    long reads_ok;
    uint64_t last_generation;
} Reader;

static void *reader_main(void *arg) {
    Reader *r = arg;
    while (!atomic_load(&reader_stop)) {
        VrpPose pose;
        uint64_t generation;
        VrpStatus st = vrp_get_transform(r->ctx, &pose, &generation);
        if (st == VRP_STATUS_NO_RESULT || st == VRP_STATUS_BUSY) continue;
        assert(st == VRP_STATUS_OK);
        assert(generation >= r->last_generation && generation >= 1 && generation <= ROUNDS);
        Pose g = from_vrp(pose), truth = round_truth[generation - 1];
        assert(distance(g.p, truth.p) < 1e-4 && angle_deg(g.q, truth.q) < 1e-3);
        r->last_generation = generation;
        r->reads_ok++;
    }
    return NULL;
}

static void test_concurrent_reads(void) {
    Scene s = make_scene();
    VrpContext *ctx = NULL;
    OK(NULL, vrp_context_create(&ctx));
    configure(ctx, &s, 10);
    Reader reader = {ctx, 0, 0};
    pthread_t thread;
    atomic_store(&reader_stop, 0);
    assert(pthread_create(&thread, NULL, reader_main, &reader) == 0);
    int64_t t = 0;
    for (int round = 0; round < ROUNDS; round++) {
        s.world_from_rig_true = pose_make(uniform(-1, 1), 0, uniform(-1, 1),
                                          quat_axis_angle(0, 1, 0, uniform(-PI, PI)));
        round_truth[round] = s.world_from_rig_true;
        OK(ctx, vrp_calibration_begin(ctx));
        feed_samples(ctx, &s, 10, &t, round % 2);
    }
    /* Let the reader see the last generation before stopping it. */
    while (reader.last_generation < ROUNDS) {
        VrpPose pose;
        uint64_t generation = 0;
        OK(ctx, vrp_get_transform(ctx, &pose, &generation));
        assert(generation == ROUNDS);
        sched_yield();
    }
    atomic_store(&reader_stop, 1);
    assert(pthread_join(thread, NULL) == 0);
    printf("  %ld concurrent reads, all whole\n", reader.reads_ok);
    vrp_context_destroy(ctx);
    printf("ok concurrent reads\n");
}

static void test_null_pointers(void) {
    VrpContext *ctx = NULL;
    OK(NULL, vrp_context_create(&ctx));
    VrpPose p = {{0, 0, 0}, {0, 0, 0, 1}};
    VrpCvPose cv = {{0, 0, 0}, {0, 0, 1}};
    VrpConfig c;
    VrpStatusInfo st;
    VrpResult r;
    VrpSessionSettings ss;
    VrpStatusDetails sd;
    VrpRecordStats rs;
    VrpCameraConfig cam;
    VrpFrameStats fs;
    VrpDetection det;
    uint8_t pixel[4] = {0, 0, 0, 0};
    int64_t ts;
    uint64_t g;
    char buf[16];
    size_t n;
    const VrpStatus NP = VRP_STATUS_NULL_POINTER;
    OK(ctx, vrp_config_default(&c));
    OK(ctx, vrp_session_settings_default(&ss));
    memset(&cam, 0, sizeof cam);

    EXPECT(NULL, vrp_context_create(NULL), NP);
    vrp_context_destroy(NULL);
    EXPECT(NULL, vrp_config_default(NULL), NP);
    EXPECT(NULL, vrp_get_config(NULL, &c), NP);
    EXPECT(ctx, vrp_get_config(ctx, NULL), NP);
    EXPECT(NULL, vrp_set_config(NULL, &c), NP);
    EXPECT(ctx, vrp_set_config(ctx, NULL), NP);
    EXPECT(NULL, vrp_feed_vr_pose(NULL, 0, &p, &p), NP);
    EXPECT(ctx, vrp_feed_vr_pose(ctx, 0, NULL, &p), NP);
    EXPECT(ctx, vrp_feed_vr_pose(ctx, 0, &p, NULL), NP);
    EXPECT(NULL, vrp_feed_observation(NULL, 0, &p, &p), NP);
    EXPECT(ctx, vrp_feed_observation(ctx, 0, NULL, &p), NP);
    EXPECT(ctx, vrp_feed_observation(ctx, 0, &p, NULL), NP);
    EXPECT(NULL, vrp_feed_observation_opencv(NULL, 0, &cv, &cv), NP);
    EXPECT(ctx, vrp_feed_observation_opencv(ctx, 0, NULL, &cv), NP);
    EXPECT(ctx, vrp_feed_observation_opencv(ctx, 0, &cv, NULL), NP);
    {
        VrpAccelSample a = {0, 0.0, -9.8, 0.0};
        EXPECT(NULL, vrp_feed_accel(NULL, &a, 1), NP);
        EXPECT(ctx, vrp_feed_accel(ctx, NULL, 1), NP);
        OK(ctx, vrp_feed_accel(ctx, NULL, 0));
        OK(ctx, vrp_feed_accel(ctx, &a, 1));
    }
    EXPECT(NULL, vrp_calibration_begin(NULL), NP);
    EXPECT(NULL, vrp_calibration_cancel(NULL), NP);
    EXPECT(NULL, vrp_calibration_status(NULL, &st), NP);
    EXPECT(ctx, vrp_calibration_status(ctx, NULL), NP);
    EXPECT(NULL, vrp_calibration_result(NULL, &r), NP);
    EXPECT(ctx, vrp_calibration_result(ctx, NULL), NP);
    EXPECT(NULL, vrp_calibration_failure(NULL, buf, sizeof buf, &n), NP);
    EXPECT(ctx, vrp_calibration_failure(ctx, NULL, sizeof buf, &n), NP);
    EXPECT(NULL, vrp_get_transform(NULL, &p, &g), NP);
    EXPECT(ctx, vrp_get_transform(ctx, NULL, &g), NP);
    EXPECT(ctx, vrp_get_transform(ctx, &p, NULL), NP);
    EXPECT(NULL, vrp_last_error(NULL, buf, sizeof buf, &n), NP);
    EXPECT(ctx, vrp_last_error(ctx, NULL, sizeof buf, &n), NP);
    EXPECT(NULL, vrp_session_settings_default(NULL), NP);
    EXPECT(NULL, vrp_get_session_settings(NULL, &ss), NP);
    EXPECT(ctx, vrp_get_session_settings(ctx, NULL), NP);
    EXPECT(NULL, vrp_set_session_settings(NULL, &ss), NP);
    EXPECT(ctx, vrp_set_session_settings(ctx, NULL), NP);
    EXPECT(NULL, vrp_calibration_status_details(NULL, &sd), NP);
    EXPECT(ctx, vrp_calibration_status_details(ctx, NULL), NP);
    EXPECT(NULL, vrp_save(NULL, "x.json"), NP);
    EXPECT(ctx, vrp_save(ctx, NULL), NP);
    EXPECT(NULL, vrp_load(NULL, "x.json"), NP);
    EXPECT(ctx, vrp_load(ctx, NULL), NP);
    EXPECT(NULL, vrp_record_start(NULL, "folder"), NP);
    EXPECT(ctx, vrp_record_start(ctx, NULL), NP);
    EXPECT(NULL, vrp_record_stop(NULL), NP);
    EXPECT(NULL, vrp_record_stats(NULL, &rs), NP);
    EXPECT(ctx, vrp_record_stats(ctx, NULL), NP);
    EXPECT(NULL, vrp_set_camera(NULL, &cam), NP);
    EXPECT(ctx, vrp_set_camera(ctx, NULL), NP);
    EXPECT(NULL, vrp_feed_frame(NULL, pixel, 1, 1, 4, VRP_PIXEL_FORMAT_RGBA32, 0), NP);
    EXPECT(ctx, vrp_feed_frame(ctx, NULL, 1, 1, 4, VRP_PIXEL_FORMAT_RGBA32, 0), NP);
    EXPECT(NULL, vrp_get_detections(NULL, &det, 1, &n, &ts), NP);
    EXPECT(ctx, vrp_get_detections(ctx, &det, 1, NULL, &ts), NP);
    EXPECT(ctx, vrp_get_detections(ctx, NULL, 1, &n, &ts), NP);
    EXPECT(NULL, vrp_frame_stats(NULL, &fs), NP);
    EXPECT(ctx, vrp_frame_stats(ctx, NULL), NP);
    EXPECT(NULL, vrp_flush(NULL, 0), NP);
    VrpWatchStatus ws;
    EXPECT(NULL, vrp_watch_status(NULL, &ws), NP);
    EXPECT(ctx, vrp_watch_status(ctx, NULL), NP);
    EXPECT(NULL, vrp_watch_reset(NULL), NP);
    EXPECT(NULL, vrp_watch_set_enabled(NULL, 1), NP);
    /* Nothing calibrated: the watch is off, and there is nothing to reset. */
    OK(ctx, vrp_watch_status(ctx, &ws));
    assert(ws.state == VRP_WATCH_STATE_OFF && ws.enabled == 1 && ws.drift == 0);
    assert(ws.kind == VRP_DRIFT_KIND_NONE && ws.frames_tested == 0);
    EXPECT(ctx, vrp_watch_reset(ctx), VRP_STATUS_NO_RESULT);
    EXPECT(ctx, vrp_watch_set_enabled(ctx, 2), VRP_STATUS_INVALID_ARGUMENT);
    /* Not recording: stopping is a no-op. */
    OK(ctx, vrp_record_stop(ctx));
    OK(ctx, vrp_record_stats(ctx, &rs));
    assert(rs.recording == 0 && rs.frames_received == 0);

    /* Functions without failure modes. */
    assert(vrp_abi_version() == VRP_ABI_VERSION);
    assert(strncmp(vrp_version_string(), "vrparity ", 9) == 0);
    assert(strcmp(vrp_status_name(VRP_STATUS_NULL_POINTER), "VRP_STATUS_NULL_POINTER") == 0);
    assert(strcmp(vrp_status_name(VRP_STATUS_PANIC), "VRP_STATUS_PANIC") == 0);
    assert(strcmp(vrp_status_name(12345u), "VRP_STATUS_UNKNOWN") == 0);
    int64_t a = vrp_clock_us(), b = vrp_clock_us();
    assert(a >= 0 && b >= a);

    vrp_context_destroy(ctx);
    printf("ok null pointers\n");
}

static void test_bad_numbers(void) {
    VrpContext *ctx = NULL;
    OK(NULL, vrp_context_create(&ctx));
    VrpPose good = {{0, 1.6f, 0}, {0, 0, 0, 1}};
    VrpPose bad = good;
    const float nan = (float)NAN, inf = (float)INFINITY;

    bad.position.x = nan;
    EXPECT(ctx, vrp_feed_vr_pose(ctx, 0, &bad, &good), VRP_STATUS_NOT_FINITE);
    bad = good;
    bad.rotation.w = inf;
    EXPECT(ctx, vrp_feed_vr_pose(ctx, 0, &good, &bad), VRP_STATUS_NOT_FINITE);
    bad = good;
    bad.rotation.y = nan;
    EXPECT(ctx, vrp_feed_observation(ctx, 0, &good, &bad), VRP_STATUS_NOT_FINITE);

    bad = good;
    bad.rotation.w = 1.01f; /* |q| - 1 = 1e-2 > 1e-3 */
    EXPECT(ctx, vrp_feed_vr_pose(ctx, 0, &bad, &good), VRP_STATUS_NOT_UNIT_QUATERNION);
    EXPECT(ctx, vrp_feed_observation(ctx, 0, &bad, &good), VRP_STATUS_NOT_UNIT_QUATERNION);
    bad.rotation.w = 0.f; /* the zero quaternion */
    EXPECT(ctx, vrp_feed_observation(ctx, 0, &good, &bad), VRP_STATUS_NOT_UNIT_QUATERNION);
    bad.rotation.w = 1.0005f; /* within tolerance: renormalised and accepted */
    OK(ctx, vrp_feed_vr_pose(ctx, 0, &bad, &good));

    VrpCvPose cv = {{0.1, 0.2, 0.3}, {0, 0, 2}};
    VrpCvPose cv_bad = cv;
    cv_bad.tvec[2] = (double)nan;
    EXPECT(ctx, vrp_feed_observation_opencv(ctx, 0, &cv, &cv_bad), VRP_STATUS_NOT_FINITE);
    OK(ctx, vrp_feed_observation_opencv(ctx, 0, &cv, &cv));

    {
        VrpAccelSample a[2] = {{0, 0.0, -9.8, 0.0}, {5000, 0.0, (double)nan, 0.0}};
        EXPECT(ctx, vrp_feed_accel(ctx, a, 2), VRP_STATUS_NOT_FINITE);
        char msg[256];
        OK(ctx, vrp_last_error(ctx, msg, sizeof msg, NULL));
        assert(strstr(msg, "readings[1]") != NULL);
        EXPECT(ctx, vrp_feed_accel(ctx, a, (size_t)VRP_MAX_ACCEL_READINGS + 1), VRP_STATUS_INVALID_ARGUMENT);
        VrpSessionSettings settings;
        OK(ctx, vrp_get_session_settings(ctx, &settings));
        settings.level_with_gravity = 2;
        EXPECT(ctx, vrp_set_session_settings(ctx, &settings), VRP_STATUS_INVALID_ARGUMENT);
    }

    VrpConfig c0, c;
    OK(ctx, vrp_get_config(ctx, &c0));
    c = c0;
    c.head_marker_size_m = nan;
    EXPECT(ctx, vrp_set_config(ctx, &c), VRP_STATUS_NOT_FINITE);
    c = c0;
    c.center_eye_from_head_marker.rotation.x = 0.5f;
    EXPECT(ctx, vrp_set_config(ctx, &c), VRP_STATUS_NOT_UNIT_QUATERNION);
    c = c0;
    c.method = 42;
    EXPECT(ctx, vrp_set_config(ctx, &c), VRP_STATUS_INVALID_ARGUMENT);
    c = c0;
    c.sample_count = 0;
    EXPECT(ctx, vrp_set_config(ctx, &c), VRP_STATUS_INVALID_CONFIG);
    c = c0;
    c.head_marker_id = c.table_marker_id;
    EXPECT(ctx, vrp_set_config(ctx, &c), VRP_STATUS_INVALID_CONFIG);
    c = c0;
    c.table_marker_size_m = -0.1f;
    EXPECT(ctx, vrp_set_config(ctx, &c), VRP_STATUS_INVALID_CONFIG);
    VrpConfig now;
    OK(ctx, vrp_get_config(ctx, &now));
    assert(memcmp(&now, &c0, sizeof now) == 0); /* rejected configs change nothing */

    vrp_context_destroy(ctx);
    printf("ok bad numbers\n");
}

static void test_last_error(void) {
    VrpContext *ctx = NULL;
    OK(NULL, vrp_context_create(&ctx));
    char buf[256];
    size_t needed = 12345;

    OK(ctx, vrp_last_error(ctx, buf, sizeof buf, &needed)); /* nothing failed yet */
    assert(needed == 1 && buf[0] == '\0');

    VrpPose good = {{0, 0, 0}, {0, 0, 0, 1}};
    VrpPose bad = {{0, 0, 0}, {0, 0, 0, 2}};
    EXPECT(ctx, vrp_feed_observation(ctx, 0, &good, &bad), VRP_STATUS_NOT_UNIT_QUATERNION);

    /* Size query. */
    EXPECT(ctx, vrp_last_error(ctx, NULL, 0, &needed), VRP_STATUS_BUFFER_TOO_SMALL);
    assert(needed > 20 && needed < sizeof buf);
    /* Full copy. */
    size_t needed2 = 0;
    OK(ctx, vrp_last_error(ctx, buf, sizeof buf, &needed2));
    assert(needed2 == needed && strlen(buf) == needed - 1);
    assert(strstr(buf, "vrp_feed_observation") != NULL);
    assert(strstr(buf, "camera_from_head_marker") != NULL);
    /* Exactly fitting. */
    char exact[256];
    OK(ctx, vrp_last_error(ctx, exact, needed, NULL));
    assert(strcmp(exact, buf) == 0);
    /* Truncated: NUL-terminated prefix, reported. */
    char small[8];
    memset(small, 'X', sizeof small);
    EXPECT(ctx, vrp_last_error(ctx, small, sizeof small, &needed2), VRP_STATUS_BUFFER_TOO_SMALL);
    assert(needed2 == needed);
    assert(small[7] == '\0' && strlen(small) == 7 && strncmp(small, buf, 7) == 0);
    char one[1] = {'X'};
    EXPECT(ctx, vrp_last_error(ctx, one, 1, NULL), VRP_STATUS_BUFFER_TOO_SMALL);
    assert(one[0] == '\0');
    /* Reading the error does not change it; a success does not clear it. */
    OK(ctx, vrp_feed_vr_pose(ctx, 0, &good, &good));
    OK(ctx, vrp_last_error(ctx, exact, sizeof exact, NULL));
    assert(strcmp(exact, buf) == 0);
    /* A new failure replaces it. */
    EXPECT(ctx, vrp_get_config(ctx, NULL), VRP_STATUS_NULL_POINTER);
    OK(ctx, vrp_last_error(ctx, exact, sizeof exact, NULL));
    assert(strstr(exact, "vrp_get_config") != NULL);

    vrp_context_destroy(ctx);
    printf("ok last error\n");
}

/* ---- frames: RGBA32 bottom-up, as Unity's GetPixels32 gives them ---- */

/* Reads the raw RGBA frame written by tests/c_harness.rs (rows bottom-up),
 * feeds it, waits for the worker and prints every detection as
 * "detection id has_pose x0 y0 x1 y1 x2 y2 x3 y3" (%.17g: exact doubles) for
 * the Rust side to compare with its own FrameProcessor run. */
static void test_feed_frame(int argc, char **argv) {
    if (argc != 8) {
        printf("skipped feed_frame (no frame given: run through cargo test --test c_harness)\n");
        return;
    }
    VrpCameraConfig cam;
    memset(&cam, 0, sizeof cam);
    cam.width = (uint32_t)strtoul(argv[2], NULL, 10);
    cam.height = (uint32_t)strtoul(argv[3], NULL, 10);
    cam.fx = strtod(argv[4], NULL);
    cam.fy = strtod(argv[5], NULL);
    cam.cx = strtod(argv[6], NULL);
    cam.cy = strtod(argv[7], NULL);
    cam.dictionary = VRP_DICTIONARY_APRILTAG_36H11;
    size_t row = (size_t)cam.width * 4, size = row * cam.height;
    uint8_t *pixels = malloc(size);
    assert(pixels);
    FILE *f = fopen(argv[1], "rb");
    assert(f && fread(pixels, 1, size, f) == size);
    fclose(f);

    VrpContext *ctx = NULL;
    OK(NULL, vrp_context_create(&ctx));
    int32_t stride = -(int32_t)row;
    EXPECT(ctx, vrp_feed_frame(ctx, pixels, cam.width, cam.height, stride, VRP_PIXEL_FORMAT_RGBA32, 7),
           VRP_STATUS_CAMERA_NOT_SET);
    OK(ctx, vrp_set_camera(ctx, &cam));
    EXPECT(ctx, vrp_feed_frame(ctx, pixels, cam.width, cam.height, stride + 1, VRP_PIXEL_FORMAT_RGBA32, 7),
           VRP_STATUS_INVALID_ARGUMENT);
    char msg[512];
    OK(ctx, vrp_last_error(ctx, msg, sizeof msg, NULL));
    assert(strstr(msg, "stride_bytes") != NULL);
    EXPECT(ctx, vrp_feed_frame(ctx, pixels, cam.width, cam.height, stride, 99, 7), VRP_STATUS_INVALID_ARGUMENT);
    size_t count = 0;
    EXPECT(ctx, vrp_get_detections(ctx, NULL, 0, &count, NULL), VRP_STATUS_NO_RESULT);

    OK(ctx, vrp_feed_frame(ctx, pixels, cam.width, cam.height, stride, VRP_PIXEL_FORMAT_RGBA32, 7));
    free(pixels); /* the call copied what it needs */
    OK(ctx, vrp_flush(ctx, 60000));

    VrpFrameStats stats;
    OK(ctx, vrp_frame_stats(ctx, &stats));
    assert(stats.frames_received == 1 && stats.frames_processed == 1 && stats.frames_dropped == 0);
    assert(stats.frames_pending == 0 && stats.detection_errors == 0);
    assert(stats.last_worker_status == VRP_STATUS_OK);

    VrpDetection one;
    int64_t ts = 0;
    EXPECT(ctx, vrp_get_detections(ctx, &one, 1, &count, &ts), VRP_STATUS_BUFFER_TOO_SMALL);
    assert(count >= 2 && ts == 7);
    VrpDetection *all = calloc(count, sizeof *all);
    assert(all);
    size_t again = 0;
    OK(ctx, vrp_get_detections(ctx, all, count, &again, &ts));
    assert(again == count && all[0].id == one.id);
    int seen_table = 0, seen_head = 0;
    for (size_t i = 0; i < count; i++) {
        const VrpDetection *d = &all[i];
        printf("detection %d %u", d->id, d->has_pose);
        for (int k = 0; k < 4; k++) {
            printf(" %.17g %.17g", d->corners_px[k].x, d->corners_px[k].y);
        }
        printf("\n");
        if (d->id == 0 || d->id == 1) {
            assert(d->has_pose == 1);
            /* In front of the camera (Unity camera: +Z forward). */
            assert(d->camera_from_marker.position.z > 0.1f);
            assert(d->reprojection_error_px >= 0.0f && d->reprojection_error_px < 1.0f);
            seen_table |= d->id == 0;
            seen_head |= d->id == 1;
        }
    }
    assert(seen_table && seen_head);
    free(all);
    vrp_context_destroy(ctx);
    printf("ok feed_frame (%zu detections)\n", count);
}

int main(int argc, char **argv) {
    printf("vrparity C harness against %s (ABI %u)\n", vrp_version_string(), vrp_abi_version());
    test_calibration();
    test_calibration_failure();
    test_concurrent_reads();
    test_null_pointers();
    test_bad_numbers();
    test_last_error();
    test_feed_frame(argc, argv);
    printf("all C harness checks passed\n");
    return 0;
}
