/*
 * The head-offset procedure (issue 15) through the C ABI, as a Unity host
 * runs it: camera set, procedure begun, VR poses and grey frames fed (the
 * worker collects and solves), status polled, the result applied to the
 * configuration, saved and loaded back. Built and run by tests/c_harness.rs:
 *
 *   head_offset <script.txt> <save path>
 *
 * script lines: camera W H fx fy cx cy; head ID SIZE_M;
 *   truth PX PY PZ QX QY QZ QW LATENCY_US  (the true mounting, to check against)
 *   pose TS EYE(PX PY PZ QX QY QZ QW)      (rig_from_center_eye; the rig is identity)
 *   frame TS FILE                          (FILE: W*H grey bytes, top row first)
 */
#include "expect.h"

static int read_floats(const char **s, float *v, int n) {
    for (int i = 0; i < n; i++) {
        char *end;
        v[i] = strtof(*s, &end);
        if (end == *s) return 0;
        *s = end;
    }
    return 1;
}

static const char *after(const char *line, const char *key) {
    size_t n = strlen(key);
    return strncmp(line, key, n) == 0 && line[n] == ' ' ? line + n + 1 : NULL;
}

typedef struct {
    int64_t t;
    VrpPose eye;
} PoseLine;
typedef struct {
    int64_t t;
    char file[1024];
} FrameLine;

static double angle_deg(VrpQuat a, VrpQuat b) {
    double d = fabs((double)a.x * b.x + (double)a.y * b.y + (double)a.z * b.z + (double)a.w * b.w);
    if (d > 1.0) d = 1.0;
    return 2.0 * acos(d) * 180.0 / 3.14159265358979323846;
}

static double distance_mm(VrpVec3 a, VrpVec3 b) {
    double dx = a.x - b.x, dy = a.y - b.y, dz = a.z - b.z;
    return sqrt(dx * dx + dy * dy + dz * dz) * 1000.0;
}

static int same_pose(VrpPose a, VrpPose b) { return memcmp(&a, &b, sizeof a) == 0; }

int main(int argc, char **argv) {
    if (argc != 3) {
        fprintf(stderr, "usage: head_offset <script.txt> <save path>\n");
        return 2;
    }
    FILE *in = fopen(argv[1], "r");
    assert(in);
    VrpCameraConfig cam;
    memset(&cam, 0, sizeof cam);
    cam.dictionary = VRP_DICTIONARY_APRILTAG_36H11;
    int32_t head_id = 1;
    float head_size = 0.08f, truth[8];
    size_t n_poses = 0, n_frames = 0, cap_p = 1024, cap_f = 256;
    PoseLine *poses = malloc(cap_p * sizeof *poses);
    FrameLine *frames = malloc(cap_f * sizeof *frames);
    assert(poses && frames);
    static char line[4096];
    while (fgets(line, sizeof line, in)) {
        line[strcspn(line, "\n")] = 0;
        const char *s;
        if ((s = after(line, "camera"))) {
            assert(sscanf(s, "%u %u %lf %lf %lf %lf", &cam.width, &cam.height, &cam.fx, &cam.fy,
                          &cam.cx, &cam.cy) == 6);
        } else if ((s = after(line, "head"))) {
            assert(sscanf(s, "%d %f", &head_id, &head_size) == 2);
        } else if ((s = after(line, "truth"))) {
            assert(read_floats(&s, truth, 8));
        } else if ((s = after(line, "pose"))) {
            if (n_poses == cap_p) poses = realloc(poses, (cap_p *= 2) * sizeof *poses);
            assert(poses);
            PoseLine *p = &poses[n_poses++];
            char *end;
            p->t = strtoll(s, &end, 10);
            s = end;
            float v[7];
            assert(read_floats(&s, v, 7));
            VrpPose e = {{v[0], v[1], v[2]}, {v[3], v[4], v[5], v[6]}};
            p->eye = e;
        } else if ((s = after(line, "frame"))) {
            if (n_frames == cap_f) frames = realloc(frames, (cap_f *= 2) * sizeof *frames);
            assert(frames);
            FrameLine *f = &frames[n_frames++];
            assert(sscanf(s, "%lld %1023s", (long long *)&f->t, f->file) == 2);
        } else {
            fprintf(stderr, "unknown line: %s\n", line);
            return 1;
        }
    }
    fclose(in);

    VrpContext *ctx = NULL;
    OK(NULL, vrp_context_create(&ctx));
    assert(vrp_abi_version() == VRP_ABI_VERSION && VRP_ABI_VERSION == 6);

    /* NULL checks and the order of calls. */
    VrpHeadOffsetStatus st;
    VrpHeadOffsetResult res;
    EXPECT(NULL, vrp_head_offset_begin(NULL, 0), VRP_STATUS_NULL_POINTER);
    EXPECT(ctx, vrp_head_offset_status(ctx, NULL), VRP_STATUS_NULL_POINTER);
    EXPECT(ctx, vrp_head_offset_result(ctx, NULL), VRP_STATUS_NULL_POINTER);
    EXPECT(ctx, vrp_head_offset_result(ctx, &res), VRP_STATUS_NO_RESULT);
    EXPECT(ctx, vrp_head_offset_apply(ctx, 1), VRP_STATUS_NO_RESULT);
    EXPECT(ctx, vrp_head_offset_begin(ctx, 0), VRP_STATUS_CAMERA_NOT_SET);
    OK(ctx, vrp_head_offset_status(ctx, &st));
    assert(st.state == VRP_HEAD_OFFSET_STATE_IDLE);

    VrpConfig config;
    OK(ctx, vrp_get_config(ctx, &config));
    config.head_marker_id = head_id;
    config.head_marker_size_m = head_size;
    OK(ctx, vrp_set_config(ctx, &config));
    VrpPose nominal = config.center_eye_from_head_marker;
    OK(ctx, vrp_set_camera(ctx, &cam));
    /* 3 s of motion are enough for this check (the accuracy tests use 4 s). */
    OK(ctx, vrp_head_offset_begin(ctx, 3000));

    size_t w = cam.width, h = cam.height, next = 0;
    uint8_t *grey = malloc(w * h);
    assert(grey);
    int saw_partial = 0;
    for (size_t i = 0; i < n_frames; i++) {
        while (next < n_poses && (next == 0 || poses[next - 1].t < frames[i].t)) {
            VrpPose rig = {{0, 0, 0}, {0, 0, 0, 1}};
            OK(ctx, vrp_feed_vr_pose(ctx, poses[next].t, &rig, &poses[next].eye));
            next++;
        }
        FILE *f = fopen(frames[i].file, "rb");
        assert(f && fread(grey, 1, w * h, f) == w * h);
        fclose(f);
        OK(ctx, vrp_feed_frame(ctx, grey, cam.width, cam.height, (int32_t)w, VRP_PIXEL_FORMAT_GRAY8,
                               frames[i].t));
        OK(ctx, vrp_flush(ctx, 60000));
        OK(ctx, vrp_head_offset_status(ctx, &st));
        assert(st.progress >= 0.0f && st.progress <= 1.0f);
        if (st.state == VRP_HEAD_OFFSET_STATE_COLLECTING) {
            saw_partial |= st.progress > 0.05f && st.progress < 0.95f;
        }
        if (st.state == VRP_HEAD_OFFSET_STATE_DONE || st.state == VRP_HEAD_OFFSET_STATE_FAILED) break;
    }
    free(grey);
    char guidance[512];
    OK(ctx, vrp_head_offset_guidance(ctx, guidance, sizeof guidance, NULL));
    OK(ctx, vrp_head_offset_status(ctx, &st));
    printf("state %u progress %.2f coverage %.2f turned %.0f nodded %.0f views %u: %s\n", st.state,
           st.progress, st.coverage, st.turn_range_deg, st.nod_range_deg, st.views, guidance);
    assert(saw_partial);
    assert(st.state == VRP_HEAD_OFFSET_STATE_DONE);

    OK(ctx, vrp_head_offset_result(ctx, &res));
    VrpVec3 tp = {truth[0], truth[1], truth[2]};
    VrpQuat tq = {truth[3], truth[4], truth[5], truth[6]};
    double dp = distance_mm(res.center_eye_from_head_marker.position, tp);
    double da = angle_deg(res.center_eye_from_head_marker.rotation, tq);
    double dl = fabs((double)res.camera_latency_us - truth[7]);
    printf("head offset off by %.3f mm, %.4f deg; latency %lld us (truth %.0f, se %.1f); %u used, %u rejected, %.3f px\n",
           dp, da, (long long)res.camera_latency_us, truth[7], res.latency_std_error_us,
           res.samples_used, res.samples_rejected, res.residual_rms_px);
    assert(dp < 1.0 && da < 0.2 && dl < 3000.0);
    assert(res.position_std_error_mm[0] > 0.0f && res.latency_std_error_us > 0.0f);

    /* Applied, it is the configuration's; saved and loaded, it stays. */
    OK(ctx, vrp_head_offset_apply(ctx, 1));
    OK(ctx, vrp_get_config(ctx, &config));
    assert(same_pose(config.center_eye_from_head_marker, res.center_eye_from_head_marker));
    assert(!same_pose(config.center_eye_from_head_marker, nominal));
    VrpSessionSettings settings;
    OK(ctx, vrp_get_session_settings(ctx, &settings));
    assert(settings.camera_latency_us == (res.camera_latency_us < 0 ? 0 : res.camera_latency_us));
    OK(ctx, vrp_save(ctx, argv[2]));
    vrp_context_destroy(ctx);

    VrpContext *again = NULL;
    OK(NULL, vrp_context_create(&again));
    OK(again, vrp_load(again, argv[2]));
    VrpConfig loaded;
    OK(again, vrp_get_config(again, &loaded));
    assert(same_pose(loaded.center_eye_from_head_marker, res.center_eye_from_head_marker));
    OK(again, vrp_get_session_settings(again, &settings));
    assert(settings.camera_latency_us == (res.camera_latency_us < 0 ? 0 : res.camera_latency_us));
    vrp_context_destroy(again);
    free(poses);
    free(frames);
    printf("C head-offset procedure passed\n");
    return 0;
}
