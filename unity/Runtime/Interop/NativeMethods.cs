// P/Invoke declarations of every function of include/vrparity.h, with the
// header's parameter names. HeaderTests compares them with the header.
// Conventions: `const T *` is `ref T`, an output `T *` is `out T`, `size_t` is
// UIntPtr, strings are read from IntPtr or a caller-owned byte[]; an input
// `const char *` path is a NUL-terminated UTF-8 byte[] (Utf8.ToNulTerminated).
using System;
using System.Runtime.InteropServices;

namespace VrParity.Interop
{
    /// <summary>The raw C ABI. Prefer <see cref="VrParity.VrParityContext"/>.</summary>
    public static class NativeMethods
    {
        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern uint vrp_abi_version();

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern IntPtr vrp_version_string();

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern long vrp_clock_us();

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern IntPtr vrp_status_name(uint status);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_context_create(out ContextHandle @out);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern void vrp_context_destroy(IntPtr ctx);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_config_default(out VrpConfig @out);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_get_config(ContextHandle ctx, out VrpConfig @out);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_set_config(ContextHandle ctx, ref VrpConfig config);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_session_settings_default(out VrpSessionSettings @out);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_get_session_settings(ContextHandle ctx, out VrpSessionSettings @out);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_set_session_settings(ContextHandle ctx, ref VrpSessionSettings settings);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_feed_vr_pose(
            ContextHandle ctx, long timestamp_us, ref VrpPose world_from_rig, ref VrpPose rig_from_center_eye);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_feed_observation(
            ContextHandle ctx, long timestamp_us, ref VrpPose camera_from_table_marker, ref VrpPose camera_from_head_marker);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern unsafe VrpStatus vrp_feed_accel(
            ContextHandle ctx, VrpAccelSample* readings, UIntPtr count);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_feed_observation_opencv(
            ContextHandle ctx, long timestamp_us, ref VrpCvPose camera_from_table_marker, ref VrpCvPose camera_from_head_marker);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_calibration_begin(ContextHandle ctx);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_calibration_cancel(ContextHandle ctx);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_calibration_status(ContextHandle ctx, out VrpStatusInfo @out);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_calibration_status_details(ContextHandle ctx, out VrpStatusDetails @out);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_calibration_result(ContextHandle ctx, out VrpResult @out);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_calibration_failure(
            ContextHandle ctx, [Out] byte[] buf, UIntPtr len, out UIntPtr out_needed);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_get_transform(
            ContextHandle ctx, out VrpPose out_world_from_rig, out ulong out_generation);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_save(ContextHandle ctx, byte[] path_utf8);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_load(ContextHandle ctx, byte[] path_utf8);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_last_error(
            ContextHandle ctx, [Out] byte[] buf, UIntPtr len, out UIntPtr out_needed);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_set_camera(ContextHandle ctx, ref VrpCameraConfig camera);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern unsafe VrpStatus vrp_feed_frame(
            ContextHandle ctx, byte* pixels, uint width, uint height, int stride_bytes, uint format, long timestamp_us);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_get_detections(
            ContextHandle ctx, [Out] VrpDetection[] @out, UIntPtr capacity, out UIntPtr out_count, out long out_timestamp_us);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_frame_stats(ContextHandle ctx, out VrpFrameStats @out);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_flush(ContextHandle ctx, uint timeout_ms);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_open_source(ContextHandle ctx, byte[] source);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_close_source(ContextHandle ctx);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_source_status(ContextHandle ctx, out VrpSourceStatus @out);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_source_message(
            ContextHandle ctx, [Out] byte[] buf, UIntPtr len, out UIntPtr out_needed);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_record_start(ContextHandle ctx, byte[] folder_utf8);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_record_stop(ContextHandle ctx);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_record_stats(ContextHandle ctx, out VrpRecordStats @out);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_head_offset_begin(ContextHandle ctx, uint duration_ms);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_head_offset_cancel(ContextHandle ctx);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_head_offset_status(ContextHandle ctx, out VrpHeadOffsetStatus @out);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_head_offset_guidance(
            ContextHandle ctx, [Out] byte[] buf, UIntPtr len, out UIntPtr out_needed);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_head_offset_result(ContextHandle ctx, out VrpHeadOffsetResult @out);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_head_offset_apply(ContextHandle ctx, uint apply_latency);
    
        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_watch_status(ContextHandle ctx, out VrpWatchStatus @out);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_watch_reset(ContextHandle ctx);

        [DllImport(Config.DllName, CallingConvention = CallingConvention.Cdecl)]
        public static extern VrpStatus vrp_watch_set_enabled(ContextHandle ctx, uint enabled);
    }
}
