/*
 * The drift watch (issue 17) through the C ABI, as a Unity host runs it: a
 * rendered session calibrates on its first frames (the worker converges and
 * starts the watch), then the VR runtime recenters (3.6 cm / 2°) at the event
 * frame; vrp_watch_status must raise the drift flag with kind TRACKING_JUMP
 * no earlier than the event and within 10 frames, with the offset measured.
 * Then acknowledge (vrp_watch_reset) and disable/enable. Built and run by
 * tests/c_harness.rs:
 *
 *   watch <script.txt>
 *
 * script lines: camera W H fx fy cx cy; table ID SIZE_M; head ID SIZE_M;
 *   world_from_table_marker P(3) Q(4); center_eye_from_head_marker P(3) Q(4);
 *   sample_count N; event TS OFFSET_MM DEG     (the recenter's first frame, its size)
 *   pose TS RIG(P Q) EYE(P Q)                  (world_from_rig, rig_from_center_eye)
 *   frame TS FILE                              (FILE: W*H grey bytes, top row first)
 */
#include "expect.h"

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

typedef struct {
    int64_t t;
    VrpPose rig, eye;
} PoseLine;
typedef struct {
    int64_t t;
    char file[1024];
} FrameLine;

int main(int argc, char **argv) {
    if (argc != 2) {
        fprintf(stderr, "usage: watch <script.txt>\n");
        return 2;
    }
    FILE *in = fopen(argv[1], "r");
    assert(in);
    VrpContext *ctx = NULL;
    OK(NULL, vrp_context_create(&ctx));
    assert(vrp_abi_version() == VRP_ABI_VERSION && VRP_ABI_VERSION == 6);
    VrpConfig config;
    OK(ctx, vrp_get_config(ctx, &config));
    VrpCameraConfig cam;
    memset(&cam, 0, sizeof cam);
    cam.dictionary = VRP_DICTIONARY_APRILTAG_36H11;
    int64_t event_us = -1;
    double event_mm = 0, event_deg = 0;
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
        } else if ((s = after(line, "event"))) {
            assert(sscanf(s, "%lld %lf %lf", (long long *)&event_us, &event_mm, &event_deg) == 3);
        } else if ((s = after(line, "pose"))) {
            if (n_poses == cap_p) poses = realloc(poses, (cap_p *= 2) * sizeof *poses);
            assert(poses);
            PoseLine *p = &poses[n_poses++];
            char *end;
            p->t = strtoll(s, &end, 10);
            s = end;
            assert(read_pose(&s, &p->rig) && read_pose(&s, &p->eye));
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
    assert(event_us > 0 && n_frames > 0 && n_poses > 0);

    /* Before any calibration: off, nothing to acknowledge. */
    VrpWatchStatus ws;
    OK(ctx, vrp_watch_status(ctx, &ws));
    assert(ws.state == VRP_WATCH_STATE_OFF && ws.enabled == 1);
    EXPECT(ctx, vrp_watch_reset(ctx), VRP_STATUS_NO_RESULT);

    OK(ctx, vrp_set_config(ctx, &config));
    OK(ctx, vrp_set_camera(ctx, &cam));
    OK(ctx, vrp_calibration_begin(ctx));

    size_t w = cam.width, h = cam.height, next = 0;
    uint8_t *grey = malloc(w * h);
    assert(grey);
    int watching_before_event = 0;
    long flagged_frame = -1, event_frame = -1;
    VrpWatchStatus at_flag;
    memset(&at_flag, 0, sizeof at_flag);
    for (size_t i = 0; i < n_frames; i++) {
        int64_t t = frames[i].t;
        if (t >= event_us && event_frame < 0) event_frame = (long)i;
        while (next < n_poses && (next == 0 || poses[next - 1].t < t)) {
            VrpStatus s = vrp_feed_vr_pose(ctx, poses[next].t, &poses[next].rig, &poses[next].eye);
            if (s != VRP_STATUS_CALIBRATION_FAILED) OK(ctx, s);
            next++;
        }
        FILE *f = fopen(frames[i].file, "rb");
        assert(f && fread(grey, 1, w * h, f) == w * h);
        fclose(f);
        OK(ctx, vrp_feed_frame(ctx, grey, cam.width, cam.height, (int32_t)w, VRP_PIXEL_FORMAT_GRAY8, t));
        OK(ctx, vrp_flush(ctx, 60000));
        OK(ctx, vrp_watch_status(ctx, &ws));
        if (t < event_us) {
            /* No alarm of any kind before the recenter. */
            if (ws.drift || ws.detections) {
                fprintf(stderr, "false alarm at frame %zu (t %lld): kind %u, %.1f mm\n", i,
                        (long long)t, ws.kind, ws.offset_norm_mm);
                return 1;
            }
            watching_before_event |= ws.state == VRP_WATCH_STATE_WATCHING;
        } else if (ws.drift && flagged_frame < 0) {
            flagged_frame = (long)i;
            at_flag = ws;
        }
    }
    free(grey);
    assert(watching_before_event);
    assert(flagged_frame >= 0);
    printf("recenter at frame %ld flagged at frame %ld: kind %u, %.1f mm (%.1f, %.1f, %.1f), %.2f deg, "
           "chi2 %.0f > %.0f, since %lld us; %llu tested, %llu skipped; residual %.1f mm %.2f deg\n",
           event_frame, flagged_frame, at_flag.kind, at_flag.offset_norm_mm, at_flag.offset_mm[0],
           at_flag.offset_mm[1], at_flag.offset_mm[2], at_flag.rotation_offset_deg, at_flag.statistic,
           at_flag.threshold, (long long)at_flag.change_start_us,
           (unsigned long long)at_flag.frames_tested, (unsigned long long)at_flag.frames_skipped,
           at_flag.residual_mm, at_flag.residual_deg);
    assert(flagged_frame - event_frame < 10);
    assert(at_flag.state == VRP_WATCH_STATE_DRIFTED && at_flag.drift == 1);
    assert(at_flag.kind == VRP_DRIFT_KIND_TRACKING_JUMP && at_flag.recalibrate == 1);
    assert(at_flag.detections == 1);
    assert(fabs(at_flag.offset_norm_mm - event_mm) < 8.0);
    assert(fabs(at_flag.rotation_offset_deg - event_deg) < 1.0);
    assert(at_flag.detected_at_us == frames[flagged_frame].t);
    assert(at_flag.change_start_us >= event_us && at_flag.change_start_us <= at_flag.detected_at_us);
    assert(at_flag.has_residual == 1 && at_flag.residual_mm > 10.0f);
    assert(at_flag.threshold > 0.0f && at_flag.statistic > at_flag.threshold);
    /* Latched to the end of the session. */
    OK(ctx, vrp_watch_status(ctx, &ws));
    assert(ws.drift == 1 && ws.detections == 1 && ws.frames_tested > at_flag.frames_tested);

    /* Acknowledged: the watch learns the alignment as it is now. */
    OK(ctx, vrp_watch_reset(ctx));
    OK(ctx, vrp_watch_status(ctx, &ws));
    assert(ws.state == VRP_WATCH_STATE_LEARNING && ws.drift == 0 && ws.detections == 0);
    assert(ws.kind == VRP_DRIFT_KIND_NONE && ws.learn_frames_needed > 0);
    /* Disabled: off; enabled again: learning over the current calibration. */
    OK(ctx, vrp_watch_set_enabled(ctx, 0));
    OK(ctx, vrp_watch_status(ctx, &ws));
    assert(ws.state == VRP_WATCH_STATE_OFF && ws.enabled == 0);
    OK(ctx, vrp_watch_reset(ctx)); /* no effect while disabled */
    OK(ctx, vrp_watch_status(ctx, &ws));
    assert(ws.state == VRP_WATCH_STATE_OFF);
    OK(ctx, vrp_watch_set_enabled(ctx, 1));
    OK(ctx, vrp_watch_status(ctx, &ws));
    assert(ws.state == VRP_WATCH_STATE_LEARNING && ws.enabled == 1);
    vrp_context_destroy(ctx);
    free(poses);
    free(frames);
    printf("C drift watch passed\n");
    return 0;
}
