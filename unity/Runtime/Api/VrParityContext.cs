using System;
using System.Runtime.InteropServices;
using VrParity.Interop;

namespace VrParity
{
    /// <summary>
    /// One vrparity plugin instance: configure it, feed it VR poses and camera
    /// frames (or marker observations), calibrate, read the transform to apply
    /// to the VR rig. Plain C#, no UnityEngine dependency.
    ///
    /// Every method throws a <see cref="VrParityException"/> subclass carrying the
    /// plugin's message when the plugin rejects a call, and
    /// <see cref="ObjectDisposedException"/> after <see cref="Dispose"/>.
    /// The per-frame calls (<see cref="FeedVrPose"/>, <see cref="TryGetTransform"/>,
    /// <see cref="Poll"/>) allocate nothing on success.
    /// </summary>
    public sealed class VrParityContext : IDisposable
    {
        private ContextHandle handle;
        private bool calibrating;
        private uint lastSamplesCollected = uint.MaxValue;

        /// <summary>Raised by <see cref="Poll"/> while collecting, when the sample count changed.</summary>
        public event Action<VrpStatusInfo> CalibrationProgress;

        /// <summary>Raised by <see cref="Poll"/> once a calibration begun here converged.</summary>
        public event Action<VrpResult> CalibrationSucceeded;

        /// <summary>Raised by <see cref="Poll"/> once a calibration begun here ended with a result that did not
        /// reach the precision targets (state <c>Finished</c>): the result is published, but it is not converged.</summary>
        public event Action<VrpResult> CalibrationFinishedImprecise;

        /// <summary>Raised by <see cref="Poll"/> once a calibration begun here failed, with the plugin's reason.</summary>
        public event Action<string> CalibrationFailed;

        /// <summary>Creates a context with the default configuration. Throws if the library's ABI differs from this package's.</summary>
        public VrParityContext()
        {
            CheckAbi();
            ContextHandle h;
            VrParityException.CheckNoContext(NativeMethods.vrp_context_create(out h), "vrp_context_create");
            handle = h;
        }

        /// <summary>ABI version of the loaded native library.</summary>
        public static uint LibraryAbiVersion
        {
            get
            {
                try
                {
                    return NativeMethods.vrp_abi_version();
                }
                catch (DllNotFoundException e)
                {
                    // Mono's own message names neither the library nor the fix.
                    throw new VrParityLibraryNotFoundException(e);
                }
                catch (EntryPointNotFoundException e)
                {
                    throw new VrParityLibraryNotFoundException(e);
                }
            }
        }

        /// <summary>For example "vrparity 0.1.0".</summary>
        public static string LibraryVersion
        {
            get { return Utf8.FromStatic(NativeMethods.vrp_version_string()) ?? "vrparity (unknown version)"; }
        }

        /// <summary>The plugin's monotonic clock, microseconds: stamp VR poses and frames with it.</summary>
        public static long ClockUs
        {
            get { return NativeMethods.vrp_clock_us(); }
        }

        /// <summary>The library's default configuration.</summary>
        public static VrpConfig DefaultConfig
        {
            get
            {
                VrpConfig c;
                VrParityException.CheckNoContext(NativeMethods.vrp_config_default(out c), "vrp_config_default");
                return c;
            }
        }

        /// <summary>The library's default session settings (gates, convergence targets, latency).</summary>
        public static VrpSessionSettings DefaultSessionSettings
        {
            get
            {
                VrpSessionSettings s;
                VrParityException.CheckNoContext(NativeMethods.vrp_session_settings_default(out s), "vrp_session_settings_default");
                return s;
            }
        }

        /// <summary>Throws <see cref="InvalidOperationException"/> if the native library is of another ABI version.</summary>
        public static void CheckAbi()
        {
            uint abi = LibraryAbiVersion;
            if (abi != VrpConstants.VRP_ABI_VERSION)
            {
                throw new InvalidOperationException(string.Format(
                    "the native library {0} has C ABI version {1}, this package needs version {2}: install matching versions",
                    VrParity.Interop.Config.DllName, abi, VrpConstants.VRP_ABI_VERSION));
            }
        }

        public bool IsDisposed
        {
            get { return handle == null || handle.IsClosed; }
        }

        /// <summary>The native handle, for direct <see cref="NativeMethods"/> calls.</summary>
        public ContextHandle Handle
        {
            get
            {
                var h = handle;
                if (h == null || h.IsClosed)
                {
                    throw new ObjectDisposedException("VrParityContext", "the vrparity context was disposed");
                }
                return h;
            }
        }

        /// <summary>Destroys the native context and stops its threads. Safe to call more than once.</summary>
        public void Dispose()
        {
            var h = handle;
            handle = null;
            if (h != null)
            {
                h.Dispose();
            }
            calibrating = false;
        }

        /// <summary>The configuration. Setting it is refused (BUSY) while a calibration collects.</summary>
        public VrpConfig Config
        {
            get
            {
                var h = Handle;
                VrpConfig c;
                VrParityException.Check(NativeMethods.vrp_get_config(h, out c), h);
                return c;
            }
            set
            {
                var h = Handle;
                VrParityException.Check(NativeMethods.vrp_set_config(h, ref value), h);
            }
        }

        /// <summary>
        /// Sample gates, convergence targets, timeout and camera latency. Setting them is
        /// refused (BUSY) while a calibration collects; out-of-range values are named
        /// in the <see cref="VrParityConfigException"/>.
        /// </summary>
        public VrpSessionSettings SessionSettings
        {
            get
            {
                var h = Handle;
                VrpSessionSettings s;
                VrParityException.Check(NativeMethods.vrp_get_session_settings(h, out s), h);
                return s;
            }
            set
            {
                var h = Handle;
                VrParityException.Check(NativeMethods.vrp_set_session_settings(h, ref value), h);
            }
        }

        /// <summary>
        /// Saves the configuration, the session settings and the last result (if any)
        /// to <paramref name="path"/> (the folder must exist), replacing it atomically.
        /// Throws <see cref="VrParityIoException"/> if it cannot be written.
        /// </summary>
        public void Save(string path)
        {
            var bytes = Utf8.ToNulTerminated(path, "path");
            var h = Handle;
            VrParityException.Check(NativeMethods.vrp_save(h, bytes), h);
        }

        /// <summary>
        /// Loads a file written by <see cref="Save"/>, all or nothing: its configuration
        /// and settings replace the current ones and its result is published under a
        /// new generation (the next <see cref="TryGetTransform"/> returns it).
        /// <see cref="VrParityIoException"/> if unreadable, <see cref="VrParityBadFileException"/>
        /// if not a valid calibration file.
        /// </summary>
        public void Load(string path)
        {
            var bytes = Utf8.ToNulTerminated(path, "path");
            var h = Handle;
            VrParityException.Check(NativeMethods.vrp_load(h, bytes), h);
        }

        /// <summary>
        /// Opens the plugin's own camera (<c>realsense</c>, <c>realsense:SERIAL</c>,
        /// <c>recording:PATH</c>, <c>uvc:INDEX</c>, <c>video:PATH</c>; see the package
        /// documentation) on a capture thread the plugin owns: its frames never pass
        /// through Unity's main thread. <see cref="VrParityNotSupportedException"/> when
        /// this plugin build lacks the source, <see cref="VrParityArgumentException"/> for a
        /// malformed string, <see cref="VrParityIoException"/> if it cannot be opened.
        /// </summary>
        public void OpenSource(string source)
        {
            var bytes = Utf8.ToNulTerminated(source, "source");
            var h = Handle;
            VrParityException.Check(NativeMethods.vrp_open_source(h, bytes), h);
        }

        /// <summary>Stops the plugin's own camera, if one is open.</summary>
        public void CloseSource()
        {
            var h = Handle;
            VrParityException.Check(NativeMethods.vrp_close_source(h), h);
        }

        /// <summary>State and counters of the plugin's own camera (state NONE when none is open).</summary>
        public VrpSourceStatus SourceStatus
        {
            get
            {
                var h = Handle;
                VrpSourceStatus s;
                VrParityException.Check(NativeMethods.vrp_source_status(h, out s), h);
                return s;
            }
        }

        /// <summary>
        /// Records every frame and VR pose fed from now on into <paramref name="folder"/>
        /// (created if missing, must not hold a session), in the format
        /// <c>vrparity replay</c> reads. A background thread writes; feeding never waits
        /// for the disk (frames are dropped and counted instead). Needs the camera set.
        /// </summary>
        public void StartRecording(string folder)
        {
            var bytes = Utf8.ToNulTerminated(folder, "folder");
            var h = Handle;
            VrParityException.Check(NativeMethods.vrp_record_start(h, bytes), h);
        }

        /// <summary>Stops the recording, blocking until everything queued is written; <see cref="VrParityIoException"/> if something could not be.</summary>
        public void StopRecording()
        {
            var h = Handle;
            VrParityException.Check(NativeMethods.vrp_record_stop(h), h);
        }

        /// <summary>Counters of the running (or last) recording.</summary>
        public VrpRecordStats RecordStats
        {
            get
            {
                var h = Handle;
                VrpRecordStats s;
                VrParityException.Check(NativeMethods.vrp_record_stats(h, out s), h);
                return s;
            }
        }

        /// <summary>True while a recording runs.</summary>
        public bool IsRecording
        {
            get { return RecordStats.recording != 0; }
        }

        /// <summary>
        /// Feeds the VR tracking state at <paramref name="timestampUs"/>: the rig's pose
        /// in the world and the centre eye's pose in the rig. Call it every VR frame.
        /// May complete a calibration (see <see cref="Poll"/>); throws
        /// <see cref="VrParityCalibrationFailedException"/> if that calibration failed.
        /// </summary>
        public void FeedVrPose(long timestampUs, VrpPose worldFromRig, VrpPose rigFromCenterEye)
        {
            var h = Handle;
            VrParityException.Check(NativeMethods.vrp_feed_vr_pose(h, timestampUs, ref worldFromRig, ref rigFromCenterEye), h);
        }

        /// <summary>Feeds one camera observation of both markers, Unity convention.</summary>
        public void FeedObservation(long timestampUs, VrpPose cameraFromTableMarker, VrpPose cameraFromHeadMarker)
        {
            var h = Handle;
            VrParityException.Check(
                NativeMethods.vrp_feed_observation(h, timestampUs, ref cameraFromTableMarker, ref cameraFromHeadMarker), h);
        }

        /// <summary>Feeds one observation with the marker poses as OpenCV's solvePnP gives them.</summary>
        public void FeedObservationOpenCv(long timestampUs, VrpCvPose cameraFromTableMarker, VrpCvPose cameraFromHeadMarker)
        {
            var h = Handle;
            VrParityException.Check(
                NativeMethods.vrp_feed_observation_opencv(h, timestampUs, ref cameraFromTableMarker, ref cameraFromHeadMarker), h);
        }

        /// <summary>
        /// Feeds <paramref name="count"/> accelerometer readings from <paramref name="readings"/>
        /// (colour camera frame, OpenCV axes, m/s², stamped on the frames' clock) for the
        /// level check and, with <c>VrpSessionSettings.level_with_gravity</c>, for levelling
        /// with gravity. Not needed for the plugin's own RealSense camera, which feeds its own.
        /// </summary>
        public unsafe void FeedAccel(VrpAccelSample[] readings, int count)
        {
            if (readings == null)
            {
                throw new ArgumentNullException("readings");
            }
            if (count < 0 || count > readings.Length)
            {
                throw new ArgumentOutOfRangeException("count", count, "must be between 0 and readings.Length");
            }
            var h = Handle;
            fixed (VrpAccelSample* p = readings)
            {
                VrParityException.Check(NativeMethods.vrp_feed_accel(h, count == 0 ? null : p, (UIntPtr)count), h);
            }
        }

        /// <summary>
        /// Sets the camera whose frames <see cref="FeedFrame(IntPtr,long,int,int,int,PixelFormat,long)"/>
        /// receives: size, OpenCV intrinsics and distortion, marker dictionary.
        /// </summary>
        public unsafe void SetCamera(CameraModel camera)
        {
            if (camera == null)
            {
                throw new ArgumentNullException("camera");
            }
            var c = new VrpCameraConfig();
            c.width = (uint)Math.Max(0, camera.width);
            c.height = (uint)Math.Max(0, camera.height);
            c.fx = camera.fx;
            c.fy = camera.fy;
            c.cx = camera.cx;
            c.cy = camera.cy;
            var d = camera.distortion ?? new double[5];
            if (d.Length != 5)
            {
                throw new ArgumentException("camera.distortion must have 5 values (k1, k2, p1, p2, k3), has " + d.Length, "camera");
            }
            for (int i = 0; i < 5; i++)
            {
                c.distortion[i] = d[i];
            }
            c.dictionary = Dictionaries.FromName(camera.dictionary);
            var h = Handle;
            VrParityException.Check(NativeMethods.vrp_set_camera(h, ref c), h);
        }

        /// <summary>
        /// Hands one camera frame to the plugin's detection worker (returns at once;
        /// the pixels are copied). <paramref name="pixels"/> is the LOWEST address of
        /// <paramref name="lengthBytes"/> readable bytes; rows start
        /// |<paramref name="strideBytes"/>| apart; a negative stride means the first
        /// row in memory is the image's bottom row (Unity textures, Color32[],
        /// NativeArray from GetRawTextureData). Allocates nothing.
        /// </summary>
        public unsafe void FeedFrame(IntPtr pixels, long lengthBytes, int width, int height, int strideBytes, PixelFormat format, long timestampUs)
        {
            var h = Handle;
            if (width > 0 && height > 0)
            {
                long need = (long)(height - 1) * Math.Abs((long)strideBytes) + (long)width * PixelFormats.BytesPerPixel(format);
                if (lengthBytes < need)
                {
                    throw new ArgumentException("the pixel buffer is smaller than the frame it describes", "lengthBytes");
                }
            }
            VrParityException.Check(NativeMethods.vrp_feed_frame(
                h, (byte*)pixels, (uint)Math.Max(0, width), (uint)Math.Max(0, height), strideBytes, (uint)format, timestampUs), h);
        }

        /// <summary>
        /// <see cref="FeedFrame(IntPtr,long,int,int,int,PixelFormat,long)"/> for a managed array of
        /// bytes or of 4-byte pixels (Color32[]); pinned for the call, nothing allocated.
        /// </summary>
        public void FeedFrame(Array pixels, int width, int height, int strideBytes, PixelFormat format, long timestampUs)
        {
            FrameBuffer.CheckSize(pixels, width, height, strideBytes, format);
            var pin = GCHandle.Alloc(pixels, GCHandleType.Pinned);
            try
            {
                FeedFrame(pin.AddrOfPinnedObject(), FrameBuffer.ByteLength(pixels), width, height, strideBytes, format, timestampUs);
            }
            finally
            {
                pin.Free();
            }
        }

        /// <summary>A Unity texture's pixels as Color32[] or RGBA bytes: RGBA32 rows, bottom row first.</summary>
        public void FeedFrameBottomUpRgba32(Array pixels, int width, int height, long timestampUs)
        {
            FeedFrame(pixels, width, height, -4 * width, PixelFormat.Rgba32, timestampUs);
        }

        /// <summary>
        /// Copies the markers of the most recently processed frame into <paramref name="buffer"/>;
        /// returns how many were found (more than the buffer holds: the first ones are copied).
        /// 0 before the first processed frame. Allocates nothing.
        /// </summary>
        public int GetDetections(VrpDetection[] buffer, out long frameTimestampUs)
        {
            if (buffer == null)
            {
                throw new ArgumentNullException("buffer");
            }
            var h = Handle;
            UIntPtr count;
            var s = NativeMethods.vrp_get_detections(h, buffer, new UIntPtr((uint)buffer.Length), out count, out frameTimestampUs);
            if (s == VrpStatus.NoResult)
            {
                frameTimestampUs = 0;
                return 0;
            }
            if (s != VrpStatus.BufferTooSmall)
            {
                VrParityException.Check(s, h);
            }
            return (int)count.ToUInt32();
        }

        /// <summary>Counters of the frame pipeline.</summary>
        public VrpFrameStats FrameStats
        {
            get
            {
                var h = Handle;
                VrpFrameStats s;
                VrParityException.Check(NativeMethods.vrp_frame_stats(h, out s), h);
                return s;
            }
        }

        /// <summary>Blocks until every frame fed so far was processed (tests, tools, shutdown; never per frame).</summary>
        public void Flush(uint timeoutMs)
        {
            var h = Handle;
            VrParityException.Check(NativeMethods.vrp_flush(h, timeoutMs), h);
        }

        /// <summary>Starts collecting samples; <see cref="Poll"/> then reports progress, success or failure.</summary>
        public void BeginCalibration()
        {
            var h = Handle;
            VrParityException.Check(NativeMethods.vrp_calibration_begin(h), h);
            calibrating = true;
            lastSamplesCollected = uint.MaxValue;
        }

        /// <summary>Cancels a collecting calibration; the published transform stays.</summary>
        public void CancelCalibration()
        {
            var h = Handle;
            VrParityException.Check(NativeMethods.vrp_calibration_cancel(h), h);
            calibrating = false;
        }

        /// <summary>State, progress and sample counts of the session.</summary>
        public VrpStatusInfo Status
        {
            get
            {
                var h = Handle;
                VrpStatusInfo s;
                VrParityException.Check(NativeMethods.vrp_calibration_status(h, out s), h);
                return s;
            }
        }

        /// <summary>Rejection counts by reason, standard errors so far, failure reason and the hint for the user. Allocates nothing.</summary>
        public VrpStatusDetails StatusDetails
        {
            get
            {
                var h = Handle;
                VrpStatusDetails d;
                VrParityException.Check(NativeMethods.vrp_calibration_status_details(h, out d), h);
                return d;
            }
        }

        /// <summary>True while a calibration begun with <see cref="BeginCalibration"/> has not been reported by <see cref="Poll"/>.</summary>
        public bool IsCalibrating
        {
            get { return calibrating; }
        }

        /// <summary>The last converged calibration; throws <see cref="VrParityNoResultException"/> before the first.</summary>
        public VrpResult Result
        {
            get
            {
                var h = Handle;
                VrpResult r;
                VrParityException.Check(NativeMethods.vrp_calibration_result(h, out r), h);
                return r;
            }
        }

        /// <summary>The last converged calibration, or false before the first.</summary>
        public bool TryGetResult(out VrpResult result)
        {
            var h = Handle;
            var s = NativeMethods.vrp_calibration_result(h, out result);
            if (s == VrpStatus.NoResult)
            {
                return false;
            }
            VrParityException.Check(s, h);
            return true;
        }

        /// <summary>Why the last calibration failed; empty if it did not.</summary>
        public string FailureReason
        {
            get
            {
                var h = Handle;
                UIntPtr needed;
                var s = NativeMethods.vrp_calibration_failure(h, null, UIntPtr.Zero, out needed);
                if (s != VrpStatus.BufferTooSmall)
                {
                    VrParityException.Check(s, h);
                }
                var buf = new byte[(int)needed.ToUInt32()];
                VrParityException.Check(NativeMethods.vrp_calibration_failure(h, buf, new UIntPtr((uint)buf.Length), out needed), h);
                return Utf8.FromNulTerminated(buf);
            }
        }

        /// <summary>
        /// Starts the head-offset procedure (measures the head marker's mounting and the
        /// camera latency): the user faces the camera about 1 m away and slowly turns and
        /// nods for <paramref name="durationMs"/> ms (0: 4000). Frames and VR poses are
        /// fed as usual; the plugin's worker collects and solves. Needs <see cref="SetCamera"/>.
        /// </summary>
        public void BeginHeadOffset(uint durationMs = 0)
        {
            var h = Handle;
            VrParityException.Check(NativeMethods.vrp_head_offset_begin(h, durationMs), h);
        }

        /// <summary>Stops a running head-offset procedure; the last result stays.</summary>
        public void CancelHeadOffset()
        {
            var h = Handle;
            VrParityException.Check(NativeMethods.vrp_head_offset_cancel(h), h);
        }

        /// <summary>State, progress and motion coverage of the head-offset procedure. Allocates nothing.</summary>
        public VrpHeadOffsetStatus HeadOffsetStatus
        {
            get
            {
                var h = Handle;
                VrpHeadOffsetStatus s;
                VrParityException.Check(NativeMethods.vrp_head_offset_status(h, out s), h);
                return s;
            }
        }

        /// <summary>What the user should do now ("nod as well as turn", …), or why the procedure failed.</summary>
        public string HeadOffsetGuidance
        {
            get
            {
                var h = Handle;
                UIntPtr needed;
                var s = NativeMethods.vrp_head_offset_guidance(h, null, UIntPtr.Zero, out needed);
                if (s != VrpStatus.BufferTooSmall)
                {
                    VrParityException.Check(s, h);
                }
                var buf = new byte[(int)needed.ToUInt32()];
                VrParityException.Check(NativeMethods.vrp_head_offset_guidance(h, buf, new UIntPtr((uint)buf.Length), out needed), h);
                return Utf8.FromNulTerminated(buf);
            }
        }

        /// <summary>The last measured mounting and latency, or false before the first.</summary>
        public bool TryGetHeadOffsetResult(out VrpHeadOffsetResult result)
        {
            var h = Handle;
            var s = NativeMethods.vrp_head_offset_result(h, out result);
            if (s == VrpStatus.NoResult)
            {
                return false;
            }
            VrParityException.Check(s, h);
            return true;
        }

        /// <summary>
        /// Puts the last measured result into the configuration (its
        /// <c>center_eye_from_head_marker</c> and, when <paramref name="applyLatency"/>,
        /// <c>camera_latency_us</c>), so that calibrations use it and <see cref="Save"/> stores it.
        /// </summary>
        public void ApplyHeadOffset(bool applyLatency = true)
        {
            var h = Handle;
            VrParityException.Check(NativeMethods.vrp_head_offset_apply(h, applyLatency ? 1u : 0u), h);
        }

        /// <summary>
        /// The drift watch (runs on the plugin's worker after a calibration converged or
        /// was loaded): state, the live residual, the latest detection. Allocates nothing.
        /// </summary>
        public VrpWatchStatus WatchStatus
        {
            get
            {
                var h = Handle;
                VrpWatchStatus s;
                VrParityException.Check(NativeMethods.vrp_watch_status(h, out s), h);
                return s;
            }
        }

        /// <summary>
        /// Acknowledges a drift alarm and restarts the watch over the current calibration:
        /// it learns the alignment as it is now from the next frames. Throws (NoResult)
        /// when nothing is calibrated. A new calibration restarts the watch by itself.
        /// </summary>
        public void ResetWatch()
        {
            var h = Handle;
            VrParityException.Check(NativeMethods.vrp_watch_reset(h), h);
        }

        /// <summary>Enables (the default) or disables the drift watch.</summary>
        public void SetWatchEnabled(bool enabled)
        {
            var h = Handle;
            VrParityException.Check(NativeMethods.vrp_watch_set_enabled(h, enabled ? 1u : 0u), h);
        }

        /// <summary>
        /// The published <c>world_from_rig</c> and its generation (apply it when the
        /// generation changes). False before any calibration converged, or when a
        /// publication was in progress (keep the previous pose this frame).
        /// Lock-free in the plugin; allocates nothing.
        /// </summary>
        public bool TryGetTransform(out VrpPose worldFromRig, out ulong generation)
        {
            var h = Handle;
            var s = NativeMethods.vrp_get_transform(h, out worldFromRig, out generation);
            if (s == VrpStatus.NoResult || s == VrpStatus.Busy)
            {
                return false;
            }
            VrParityException.Check(s, h);
            return true;
        }

        /// <summary>
        /// Reads the session status and raises the calibration events: progress while
        /// collecting, then success or failure once. Call it once per frame.
        /// </summary>
        public VrpStatusInfo Poll()
        {
            var status = Status;
            if (!calibrating)
            {
                return status;
            }
            switch (status.state)
            {
                case VrpSessionState.Collecting:
                    if (status.samples_collected != lastSamplesCollected)
                    {
                        lastSamplesCollected = status.samples_collected;
                        var progress = CalibrationProgress;
                        if (progress != null)
                        {
                            progress(status);
                        }
                    }
                    break;
                case VrpSessionState.Converged:
                    calibrating = false;
                    var succeeded = CalibrationSucceeded;
                    if (succeeded != null)
                    {
                        succeeded(Result);
                    }
                    break;
                case VrpSessionState.Finished:
                    calibrating = false;
                    var imprecise = CalibrationFinishedImprecise;
                    if (imprecise != null)
                    {
                        imprecise(Result);
                    }
                    break;
                case VrpSessionState.Failed:
                    calibrating = false;
                    var failed = CalibrationFailed;
                    if (failed != null)
                    {
                        failed(FailureReason);
                    }
                    break;
                default:
                    // Idle or Cancelled: cancelled from elsewhere, nothing to report.
                    calibrating = false;
                    break;
            }
            return status;
        }
    }
}
