/*
 * Replays a recorded session through the C ABI exactly as a Unity host would,
 * and checks that the calibration is bit for bit the one `replay` computes.
 * Built and run by tests/c_harness.rs, which writes the input (see there):
 *
 *   replay <replay.txt> <record folder>
 *
 * replay.txt lines (numbers as the shortest text that parses back exactly):
 *   camera W H fx fy cx cy k1 k2 p1 p2 k3
 *   table ID SIZE_M            head ID SIZE_M
 *   world_from_table_marker PX PY PZ QX QY QZ QW
 *   center_eye_from_head_marker PX PY PZ QX QY QZ QW
 *   sample_count N
 *   expected PX PY PZ QX QY QZ QW      (the f32 world_from_rig to match)
 *   pose TS  RIG(PX PY PZ QX QY QZ QW)  EYE(PX PY PZ QX QY QZ QW)
 *   frame TS FILE                      (FILE: W*H grey bytes, top row first)
 *
 * Order of feeding, the same as `replay`: every VR pose up to the frame's
 * timestamp and the first one at or after it (so the frame's capture time can
 * be interpolated), then the frame, then vrp_flush. The flush is what makes
 * the run deterministic: without it, how many later VR poses had arrived when
 * the worker thread took the frame would depend on thread timing, and the
 * head-speed gate looks at the VR poses around the frame. A Unity host does
 * not flush (it feeds and moves on), which is fine live but not repeatable.
 * After the last frame, the remaining VR poses (observations may wait for them).
 */
#include "expect.h"

typedef struct {
    int64_t timestamp_us;
    VrpPose world_from_rig, rig_from_center_eye;
} PoseLine;

typedef struct {
    int64_t timestamp_us;
    char file[1024];
} FrameLine;

static int read_pose(const char **s, VrpPose *p) {
    float v[7];
    for (int i = 0; i < 7; i++) {
        char *end;
        v[i] = strtof(*s, &end);
        if (end == *s) return 0;
        *s = end;
    }
    VrpPose r = {{v[0], v[1], v[2]}, {v[3], v[4], v[5], v[6]}};
    *p = r;
    return 1;
}

static const char *after(const char *line, const char *key) {
    size_t n = strlen(key);
    return strncmp(line, key, n) == 0 && line[n] == ' ' ? line + n + 1 : NULL;
}

static int same_bits(float a, float b) {
    uint32_t x, y;
    memcpy(&x, &a, 4);
    memcpy(&y, &b, 4);
    return x == y;
}

static int same_pose(const VrpPose *a, const VrpPose *b) {
    return same_bits(a->position.x, b->position.x) && same_bits(a->position.y, b->position.y) &&
           same_bits(a->position.z, b->position.z) && same_bits(a->rotation.x, b->rotation.x) &&
           same_bits(a->rotation.y, b->rotation.y) && same_bits(a->rotation.z, b->rotation.z) &&
           same_bits(a->rotation.w, b->rotation.w);
}

static void print_pose(const char *what, const VrpPose *p) {
    printf("%s %.9g %.9g %.9g %.9g %.9g %.9g %.9g\n", what, p->position.x, p->position.y,
           p->position.z, p->rotation.x, p->rotation.y, p->rotation.z, p->rotation.w);
}

static VrpSessionState state_of(VrpContext *ctx) {
    VrpStatusInfo info;
    OK(ctx, vrp_calibration_status(ctx, &info));
    return info.state;
}

static void feed_pose(VrpContext *ctx, const PoseLine *p) {
    VrpStatus s = vrp_feed_vr_pose(ctx, p->timestamp_us, &p->world_from_rig, &p->rig_from_center_eye);
    /* A VR pose may complete a calibration, successfully or not. */
    if (s != VRP_STATUS_CALIBRATION_FAILED) OK(ctx, s);
}

int main(int argc, char **argv) {
    if (argc != 3) {
        fprintf(stderr, "usage: replay <replay.txt> <record folder>\n");
        return 2;
    }
    FILE *in = fopen(argv[1], "r");
    assert(in);
    VrpContext *ctx = NULL;
    OK(NULL, vrp_context_create(&ctx));
    VrpConfig config;
    OK(ctx, vrp_get_config(ctx, &config));
    VrpCameraConfig cam;
    memset(&cam, 0, sizeof cam);
    cam.dictionary = VRP_DICTIONARY_APRILTAG_36H11;
    VrpPose expected;
    int have_expected = 0;
    size_t n_poses = 0, n_frames = 0, cap_poses = 1024, cap_frames = 64;
    PoseLine *poses = malloc(cap_poses * sizeof *poses);
    FrameLine *frames = malloc(cap_frames * sizeof *frames);
    assert(poses && frames);

    static char line[4096];
    while (fgets(line, sizeof line, in)) {
        line[strcspn(line, "\n")] = 0;
        const char *s;
        if ((s = after(line, "camera"))) {
            int n = sscanf(s, "%u %u %lf %lf %lf %lf %lf %lf %lf %lf %lf", &cam.width, &cam.height,
                           &cam.fx, &cam.fy, &cam.cx, &cam.cy, &cam.distortion[0],
                           &cam.distortion[1], &cam.distortion[2], &cam.distortion[3],
                           &cam.distortion[4]);
            assert(n == 11);
        } else if ((s = after(line, "table"))) {
            assert(sscanf(s, "%d %f", &config.table_marker_id, &config.table_marker_size_m) == 2);
        } else if ((s = after(line, "head"))) {
            assert(sscanf(s, "%d %f", &config.head_marker_id, &config.head_marker_size_m) == 2);
        } else if ((s = after(line, "world_from_table_marker"))) {
            assert(read_pose(&s, &config.world_from_table_marker));
        } else if ((s = after(line, "center_eye_from_head_marker"))) {
            assert(read_pose(&s, &config.center_eye_from_head_marker));
        } else if ((s = after(line, "sample_count"))) {
            assert(sscanf(s, "%u", &config.sample_count) == 1);
        } else if ((s = after(line, "expected"))) {
            assert(read_pose(&s, &expected));
            have_expected = 1;
        } else if ((s = after(line, "pose"))) {
            if (n_poses == cap_poses) {
                cap_poses *= 2;
                poses = realloc(poses, cap_poses * sizeof *poses);
                assert(poses);
            }
            PoseLine *p = &poses[n_poses++];
            char *end;
            p->timestamp_us = strtoll(s, &end, 10);
            s = end;
            assert(read_pose(&s, &p->world_from_rig) && read_pose(&s, &p->rig_from_center_eye));
        } else if ((s = after(line, "frame"))) {
            if (n_frames == cap_frames) {
                cap_frames *= 2;
                frames = realloc(frames, cap_frames * sizeof *frames);
                assert(frames);
            }
            FrameLine *f = &frames[n_frames++];
            assert(sscanf(s, "%lld %1023s", (long long *)&f->timestamp_us, f->file) == 2);
        } else {
            fprintf(stderr, "unknown line: %s\n", line);
            return 1;
        }
    }
    fclose(in);
    assert(have_expected && n_frames > 0 && n_poses > 0);

    OK(ctx, vrp_set_config(ctx, &config));
    OK(ctx, vrp_set_camera(ctx, &cam));
    /* Record what is fed, for the Rust side to replay once more. */
    OK(ctx, vrp_record_start(ctx, argv[2]));
    OK(ctx, vrp_calibration_begin(ctx));

    /* A Unity texture: RGBA32, rows bottom-up (GetPixels32 / GetRawTextureData). */
    size_t w = cam.width, h = cam.height;
    uint8_t *grey = malloc(w * h), *rgba = malloc(w * h * 4);
    assert(grey && rgba);
    size_t next = 0;
    for (size_t i = 0; i < n_frames && state_of(ctx) == VRP_SESSION_STATE_COLLECTING; i++) {
        int64_t t = frames[i].timestamp_us;
        while (next < n_poses && (next == 0 || poses[next - 1].timestamp_us < t)) {
            feed_pose(ctx, &poses[next++]);
        }
        FILE *f = fopen(frames[i].file, "rb");
        assert(f && fread(grey, 1, w * h, f) == w * h);
        fclose(f);
        for (size_t y = 0; y < h; y++) {
            const uint8_t *src = grey + (h - 1 - y) * w; /* memory row y is image row h-1-y */
            uint8_t *dst = rgba + y * w * 4;
            for (size_t x = 0; x < w; x++) {
                dst[4 * x] = dst[4 * x + 1] = dst[4 * x + 2] = src[x];
                dst[4 * x + 3] = 255;
            }
        }
        OK(ctx, vrp_feed_frame(ctx, rgba, cam.width, cam.height, -(int32_t)(w * 4),
                               VRP_PIXEL_FORMAT_RGBA32, t));
        OK(ctx, vrp_flush(ctx, 60000));
    }
    while (next < n_poses && state_of(ctx) == VRP_SESSION_STATE_COLLECTING) {
        feed_pose(ctx, &poses[next++]);
    }
    free(grey);
    free(rgba);

    VrpFrameStats stats;
    OK(ctx, vrp_frame_stats(ctx, &stats));
    assert(stats.frames_dropped == 0 && stats.detection_errors == 0);
    OK(ctx, vrp_record_stop(ctx));
    VrpRecordStats rec;
    OK(ctx, vrp_record_stats(ctx, &rec));
    assert(rec.frames_recorded == stats.frames_received && rec.frames_dropped == 0);
    assert(rec.vr_poses_recorded == next && rec.vr_poses_dropped == 0);

    VrpPose got;
    uint64_t generation = 0;
    OK(ctx, vrp_get_transform(ctx, &got, &generation));
    assert(generation == 1);
    VrpResult result;
    OK(ctx, vrp_calibration_result(ctx, &result));
    assert(same_pose(&result.world_from_rig, &got));
    print_pose("got", &got);
    print_pose("expected", &expected);
    printf("frames fed %llu, samples used %u, warnings %u\n",
           (unsigned long long)stats.frames_received, result.samples_used, result.warnings);
    if (!same_pose(&got, &expected)) {
        fprintf(stderr, "world_from_rig differs from replay's\n");
        return 1;
    }
    vrp_context_destroy(ctx);
    free(poses);
    free(frames);
    printf("C replay matches replay bit for bit\n");
    return 0;
}
