using System;
using System.Collections.Generic;
using System.IO;
using Unity.Collections;
using Unity.Collections.LowLevel.Unsafe;
using UnityEngine;
using UnityEngine.Events;
using UnityEngine.XR;
using VrParity.Interop;

namespace VrParity.Unity
{
    [Serializable] public class CalibrationProgressEvent : UnityEvent<float> { }
    [Serializable] public class CalibrationSucceededEvent : UnityEvent<string> { }
    [Serializable] public class CalibrationFailedEvent : UnityEvent<string> { }
    [Serializable] public class CalibrationStaleEvent : UnityEvent<string> { }
    /// <summary>The drift watch found a change: its kind and estimated offset.</summary>
    [Serializable] public class DriftEvent : UnityEvent<DriftReport> { }

    /// <summary>
    /// Aligns the VR rig with the real world: feeds the centre-eye pose and the
    /// camera frames to the plugin, and moves the rig when a calibration converges.
    /// A thin layer over <see cref="VrParityContext"/>; the native context is made on
    /// first use and released in OnDisable / OnDestroy, on leaving play mode and
    /// before a domain reload, which also stops the plugin's worker thread.
    ///
    /// The head pose is sampled in <c>Application.onBeforeRender</c>, after the XR
    /// pose update of the frame (the same point at which TrackedPoseDriver moves the
    /// camera), and stamped with the plugin's clock; camera frames are fed in Update.
    /// A recenter or tracking-origin change marks the calibration stale (onStale).
    /// </summary>
    [DisallowMultipleComponent]
    [AddComponentMenu("vrparity/VrParity Calibrator")]
    public sealed class VrParityCalibrator : MonoBehaviour
    {
        [Header("Rig")]
        [Tooltip("The tracking space the calibration moves: XR Origin, or OVRCameraRig's TrackingSpace.")]
        public Transform rig;
        [Tooltip("The centre-eye camera (Main Camera under the XR Origin, CenterEyeAnchor).")]
        public Transform centerEye;
        [Tooltip("The virtual head marker: a Quad child of the centre eye where the printed marker sits on the headset, +Z into the printed face.")]
        public Transform headMarker;
        [Tooltip("The virtual table marker: a Quad on the virtual table, +Z into the printed face.")]
        public Transform tableMarker;

        [Header("Markers")]
        public int tableMarkerId = 0;
        [Tooltip("Edge of the printed table marker's outer black square, metres.")]
        public float tableMarkerSizeM = 0.15f;
        public int headMarkerId = 1;
        [Tooltip("Edge of the printed head marker's outer black square, metres.")]
        public float headMarkerSizeM = 0.08f;

        [Header("Calibration")]
        [Tooltip("World Yaw: the floor never tilts (use this). Paper: the source paper's formula, for comparison. Full: no restriction, diagnostics only.")]
        public CalibrationMethod method = CalibrationMethod.WorldYaw;
        [Tooltip("Samples to collect at most (the plugin stops earlier once precise enough).")]
        public uint sampleCount = 30;

        [Header("Camera")]
        public FrameSource frameSource = FrameSource.WebCamTexture;
        [Tooltip("OpenCV intrinsics of the camera at the frame size it delivers.")]
        public CameraModel cameraModel = new CameraModel();
        [Tooltip("WebCamTexture device name (empty: the first camera).")]
        public string webCamDevice = "";
        [Tooltip("Time from exposure to the frame reaching Unity (WebCamTexture) or the plugin (Plugin Camera), milliseconds (D435i colour: 60-140). Each frame is paired with the head pose of its exposure.")]
        public float cameraLatencyMs = 80f;
        [Tooltip("Folder of a recorded session, for FrameSource.RecordedSession.")]
        public string recordedSessionFolder = "";

        [Tooltip("The plugin's own camera, for the PluginCamera source: realsense, realsense:SERIAL (plugin built with the realsense feature), uvc:0, video:PATH (uvc feature), recording:PATH (realsense feature).")]
        public string pluginCameraSource = "";
        [Tooltip("Level the real branch with the D435i's accelerometer (for a table marker mounted tilted relative to its twin). Off by default: the IMU's bias limits it to 0.1-0.3 degrees.")]
        public bool levelWithGravity = false;

        [Header("Drift watch")]
        [Tooltip("After a calibration converged or was loaded, check every camera frame's real head marker against the virtual one and report a recenter, a moved camera or a moved table (onDrift).")]
        public bool watchDrift = true;
        [Tooltip("Calibrate again by itself when the watch says the alignment is off. Off by default: a recalibration moves the world under the patient's feet, so it should be the therapist's choice.")]
        public bool recalibrateOnDrift = false;

        [Header("Persistence")]
        [Tooltip("Load the saved calibration on start and move the rig there.")]
        public bool autoLoad = true;
        [Tooltip("Save every successful calibration.")]
        public bool autoSave = true;
        [Tooltip("Relative paths are under Application.persistentDataPath.")]
        public string calibrationFile = "vrparity-calibration.json";

        [Header("Preview")]
        [Tooltip("Editor only: the camera frame with the detections outlined, in the inspector. Never drawn in a build.")]
        public bool showPreview = true;

        [Header("Events")]
        public CalibrationProgressEvent onProgress = new CalibrationProgressEvent();
        public CalibrationSucceededEvent onSucceeded = new CalibrationSucceededEvent();
        public CalibrationFailedEvent onFailed = new CalibrationFailedEvent();
        [Tooltip("The tracking origin changed (recenter, floor/device origin switch): the calibration no longer holds. Calibrate again.")]
        public CalibrationStaleEvent onStale = new CalibrationStaleEvent();
        /// <summary>A result was published without reaching the precision targets (not converged), with its summary.</summary>
        public CalibrationSucceededEvent onFinishedImprecise = new CalibrationSucceededEvent();
        [Tooltip("The drift watch found a change (kind, offset in mm and degrees). recalibrate is false for a moved camera: the alignment still holds.")]
        public DriftEvent onDrift = new DriftEvent();

        private VrParityContext context;
        private WebCamTexture webCam;
        private Color32[] webCamPixels;
        private SessionPlayer player;
        private Texture2D preview;
        private readonly PreviewCanvas canvas = new PreviewCanvas();
        private int webCamFrames;
        private FrameSizeCheck sizeCheck;
        private readonly VrpDetection[] detections = new VrpDetection[16];
        private readonly AppliedGeneration applied = new AppliedGeneration();
        private readonly CalibrationStaleness staleness = new CalibrationStaleness();
        private readonly List<XRInputSubsystem> inputSubsystems = new List<XRInputSubsystem>();
        private float progress;
        private bool hasResult;
        private VrpResult lastResult;
        private List<string> warnings = new List<string>();
        private string lastFailure = "";
        private VrpHint hint;
        private VrpFailureReason failureReason;
        private bool recording;
        private string recordingFolder = "";
        private readonly HeadOffsetMeasurement headOffset = new HeadOffsetMeasurement();
        private readonly DriftMonitor drift = new DriftMonitor();
        private bool watchEnabledInPlugin = true;

        private static readonly HashSet<VrParityCalibrator> live = new HashSet<VrParityCalibrator>();

        public bool IsCalibrating { get { return context != null && !context.IsDisposed && context.IsCalibrating; } }
        public float Progress { get { return progress; } }
        public bool HasResult { get { return hasResult; } }
        public VrpResult LastResult { get { return lastResult; } }
        public List<string> Warnings { get { return warnings; } }
        public string LastFailure { get { return lastFailure; } }
        public bool IsRecording { get { return recording; } }
        /// <summary>The head-offset procedure: running, progress, guidance or outcome.</summary>
        public HeadOffsetMeasurement HeadOffset { get { return headOffset; } }
        /// <summary>The drift watch as last read: state, live residual, latest detection.</summary>
        public DriftMonitor Drift { get { return drift; } }
        /// <summary>While collecting: what the user could do to help (the plugin's hint).</summary>
        public VrpHint Hint { get { return hint; } }
        /// <summary>The hint as a sentence for the user; empty for none.</summary>
        public string HintText { get { return Quality.HintText(hint); } }
        /// <summary>Why the last calibration failed (<see cref="VrpFailureReason.None"/> unless it did).</summary>
        public VrpFailureReason FailureReason { get { return failureReason; } }
        public Texture2D PreviewTexture { get { return preview; } }
        /// <summary>True after a recenter or tracking-origin change until the next calibration.</summary>
        public bool IsStale { get { return staleness.IsStale; } }
        public string StaleReason { get { return staleness.Reason; } }
        /// <summary>What is missing before Calibrate can work (empty when ready).</summary>
        public List<string> Problems
        {
            get { return CalibratorChecks.Problems(rig != null, centerEye != null, headMarker != null, tableMarker != null, frameSource, recordedSessionFolder, pluginCameraSource); }
        }

        /// <summary>The plugin context, created on first use.</summary>
        public VrParityContext Context
        {
            get
            {
                if (context == null || context.IsDisposed)
                {
                    context = new VrParityContext();
                    context.CalibrationProgress += OnNativeProgress;
                    context.CalibrationSucceeded += OnNativeSucceeded;
                    context.CalibrationFailed += OnNativeFailed;
                    context.CalibrationFinishedImprecise += OnNativeFinishedImprecise;
                    watchEnabledInPlugin = true; // the plugin's default
                    live.Add(this);
                }
                return context;
            }
        }

        private string CalibrationPath
        {
            get { return Path.IsPathRooted(calibrationFile) ? calibrationFile : Path.Combine(Application.persistentDataPath, calibrationFile); }
        }

        private void Start()
        {
            if (autoLoad && File.Exists(CalibrationPath))
            {
                LoadCalibration();
            }
        }

        /// <summary>
        /// Loads the saved calibration through the plugin (configuration, settings and
        /// result); the rig moves on the next Update, when the plugin publishes it.
        /// False (and a warning logged) if the file could not be loaded.
        /// </summary>
        public bool LoadCalibration()
        {
            try
            {
                Context.Load(CalibrationPath);
                VrpResult saved;
                if (Context.TryGetResult(out saved))
                {
                    lastResult = saved;
                    hasResult = true;
                    warnings = Quality.Warnings(saved);
                    staleness.Calibrated();
                    Debug.Log("vrparity: rig placed from " + CalibrationPath + " (" + Quality.Summary(saved) + ")");
                }
                return true;
            }
            catch (Exception e)
            {
                Debug.LogWarning("vrparity: could not load " + CalibrationPath + ": " + e.Message);
                return false;
            }
        }

        /// <summary>Saves the configuration, settings and last result through the plugin (atomic replace).</summary>
        public bool SaveCalibration()
        {
            try
            {
                string dir = Path.GetDirectoryName(Path.GetFullPath(CalibrationPath));
                // The plugin writes into an existing folder only.
                Directory.CreateDirectory(dir);
                Context.Save(CalibrationPath);
                return true;
            }
            catch (Exception e)
            {
                Debug.LogWarning("vrparity: could not save " + CalibrationPath + ": " + e.Message);
                return false;
            }
        }

        /// <summary>The plugin configuration from the scene: marker poses from their transforms.</summary>
        public VrpConfig BuildConfig()
        {
            if (rig == null || centerEye == null || headMarker == null || tableMarker == null)
            {
                throw new InvalidOperationException("VrParityCalibrator: " + string.Join(" ", Problems.ToArray()));
            }
            var c = VrParityContext.DefaultConfig;
            c.table_marker_id = tableMarkerId;
            c.table_marker_size_m = tableMarkerSizeM;
            c.head_marker_id = headMarkerId;
            c.head_marker_size_m = headMarkerSizeM;
            c.world_from_table_marker = UnityConversions.WorldPose(tableMarker);
            c.center_eye_from_head_marker = UnityConversions.Relative(centerEye, headMarker);
            c.method = (uint)method;
            c.sample_count = sampleCount;
            return c;
        }

        /// <summary>Starts a calibration; progress, success and failure arrive as events.</summary>
        public void Calibrate()
        {
            var problems = Problems;
            if (problems.Count > 0)
            {
                Fail(string.Join(" ", problems.ToArray()));
                return;
            }
            try
            {
                var ctx = Context;
                if (ctx.IsCalibrating)
                {
                    ctx.CancelCalibration();
                }
                var settings = LatencyPlan.For(frameSource, cameraLatencyMs).ApplyTo(ctx.SessionSettings);
                settings.level_with_gravity = levelWithGravity ? 1u : 0u;
                ctx.SessionSettings = settings;
                canvas.Invalidate();
                lastFailure = "";
                failureReason = VrpFailureReason.None;
                progress = 0f;
                PrepareFrames(ctx);
                ctx.BeginCalibration();
            }
            catch (Exception e)
            {
                Fail(e.Message);
            }
        }

        /// <summary>The configuration, the camera and the frame source, as both procedures need them.</summary>
        private void PrepareFrames(VrParityContext ctx)
        {
            if (frameSource == FrameSource.PluginCamera)
            {
                // The plugin captures on its own thread; a source that knows its
                // intrinsics (RealSense) replaces the camera model given here.
                ctx.Config = BuildConfig();
                ctx.SetCamera(cameraModel);
                if (ctx.SourceStatus.state != VrpConstants.VRP_SOURCE_STATE_STREAMING)
                {
                    ctx.OpenSource(pluginCameraSource);
                }
            }
            else if (frameSource == FrameSource.RecordedSession)
            {
                player = new SessionPlayer(RecordedSession.Load(recordedSessionFolder));
                player.Configure(ctx);
                var config = player.Session.ApplyTo(BuildConfig());
                ctx.Config = config;
            }
            else
            {
                ctx.Config = BuildConfig();
                ctx.SetCamera(cameraModel);
                sizeCheck = new FrameSizeCheck(cameraModel);
                if (frameSource == FrameSource.WebCamTexture)
                {
                    StartWebCam();
                }
            }
        }

        /// <summary>
        /// Starts measuring the head marker's mounting and the camera latency (the
        /// head-offset procedure; see <see cref="HeadOffsetMeasurement.Guidance"/>). When it
        /// succeeds the head-marker Transform moves to the measured pose under the centre eye
        /// and the latency setting is updated (Undo-able in the Editor).
        /// </summary>
        public void MeasureHeadOffset()
        {
            var problems = Problems;
            if (problems.Count > 0)
            {
                Fail(string.Join(" ", problems.ToArray()));
                return;
            }
            try
            {
                var ctx = Context;
                if (ctx.IsCalibrating)
                {
                    ctx.CancelCalibration();
                }
                lastFailure = "";
                PrepareFrames(ctx);
                headOffset.Begin(ctx, 0);
            }
            catch (Exception e)
            {
                Fail(e.Message);
            }
        }

        public void CancelHeadOffset()
        {
            if (context != null && !context.IsDisposed)
            {
                headOffset.Cancel(context);
            }
        }

        private void PollHeadOffset()
        {
            bool succeeded;
            VrpHeadOffsetResult result;
            if (!headOffset.Poll(context, out succeeded, out result))
            {
                return;
            }
            if (!succeeded)
            {
                Fail(headOffset.Text);
                return;
            }
            // The plugin's own camera pairs frames with the configured latency; the others are stamped here.
            context.ApplyHeadOffset(frameSource == FrameSource.PluginCamera);
            var pose = result.center_eye_from_head_marker;
#if UNITY_EDITOR
            UnityEditor.Undo.RecordObject(headMarker, "Measure head-marker offset");
            UnityEditor.Undo.RecordObject(this, "Measure head-marker offset");
#endif
            headMarker.position = centerEye.position + centerEye.rotation * UnityConversions.ToUnity(pose.position);
            headMarker.rotation = centerEye.rotation * UnityConversions.ToUnity(pose.rotation);
            cameraLatencyMs = HeadOffsetMeasurement.LatencySettingMs(frameSource, cameraLatencyMs, result.camera_latency_us);
        }

        public void Cancel()
        {
            if (context != null && !context.IsDisposed && context.IsCalibrating)
            {
                context.CancelCalibration();
            }
        }

        /// <summary>
        /// Records the frames and VR poses fed from now on to <paramref name="folder"/>
        /// (relative: under persistentDataPath) until StopRecording, with the plugin's
        /// background writer (the session <c>vrparity replay</c> reads).
        /// </summary>
        public void StartRecording(string folder)
        {
            StopRecording();
            string path = Path.IsPathRooted(folder) ? folder : Path.Combine(Application.persistentDataPath, folder);
            try
            {
                var ctx = Context;
                if (frameSource != FrameSource.RecordedSession)
                {
                    // session.json holds the camera and markers as they are when recording starts.
                    ctx.Config = BuildConfig();
                    ctx.SetCamera(cameraModel);
                }
                ctx.StartRecording(path);
                recording = true;
                recordingFolder = path;
                Debug.Log("vrparity: recording to " + path);
            }
            catch (Exception e)
            {
                Debug.LogError("vrparity: could not start recording to " + path + ": " + e.Message);
            }
        }

        public void StopRecording()
        {
            if (!recording)
            {
                return;
            }
            recording = false;
            if (context == null || context.IsDisposed)
            {
                return;
            }
            try
            {
                context.StopRecording();
                var stats = context.RecordStats;
                Debug.Log("vrparity: recorded " + stats.frames_recorded + " frames (" + stats.frames_dropped + " dropped) to " + recordingFolder);
            }
            catch (Exception e)
            {
                Debug.LogError("vrparity: recording to " + recordingFolder + " incomplete: " + e.Message);
            }
        }

        private void StartWebCam()
        {
            if (webCam == null)
            {
                webCam = new WebCamTexture(webCamDevice, cameraModel.width, cameraModel.height, 30);
            }
            if (!webCam.isPlaying)
            {
                webCam.Play();
            }
        }

        private void OnEnable()
        {
            // After the XR pose update of the frame: the head pose the renderer uses.
            Application.onBeforeRender += OnBeforeRender;
            WatchTrackingOrigin();
        }

        /// <summary>Listens to every running XR input subsystem's tracking-origin changes (recenter included).</summary>
        private void WatchTrackingOrigin()
        {
            UnwatchTrackingOrigin();
            SubsystemManager.GetSubsystems(inputSubsystems);
            foreach (var s in inputSubsystems)
            {
                s.trackingOriginUpdated += OnTrackingOriginUpdated;
            }
        }

        private void UnwatchTrackingOrigin()
        {
            foreach (var s in inputSubsystems)
            {
                s.trackingOriginUpdated -= OnTrackingOriginUpdated;
            }
            inputSubsystems.Clear();
        }

        private void OnTrackingOriginUpdated(XRInputSubsystem subsystem)
        {
            if (staleness.TrackingOriginChanged(hasResult, "the tracking origin changed (recenter or origin mode)"))
            {
                Debug.LogWarning("vrparity: " + staleness.Reason);
                onStale.Invoke(staleness.Reason);
            }
        }

        private void OnBeforeRender()
        {
            if (context == null || context.IsDisposed || frameSource == FrameSource.RecordedSession)
            {
                return;
            }
            try
            {
                FeedVrPose(VrParityContext.ClockUs);
            }
            catch (Exception e)
            {
                Fail(e.Message);
            }
        }

        private void Update()
        {
            if (context == null || context.IsDisposed)
            {
                return;
            }
            try
            {
                if (frameSource == FrameSource.RecordedSession)
                {
                    // One frame at a time, when the worker is free: a recording drops no frame.
                    bool wanted = context.IsCalibrating || headOffset.IsRunning || (watchDrift && hasResult);
                    if (player != null && wanted && context.FrameStats.frames_pending == 0 && !player.Step(context))
                    {
                        player = null;
                    }
                }
                else if (frameSource == FrameSource.WebCamTexture && webCam != null && webCam.isPlaying && webCam.didUpdateThisFrame)
                {
                    FeedWebCam(VrParityContext.ClockUs - LatencyPlan.For(frameSource, cameraLatencyMs).SubtractUs);
                }
                context.Poll();
                PollHeadOffset();
                PollDrift();
                hint = context.IsCalibrating ? context.StatusDetails.hint : VrpHint.None;
                VrpPose pose;
                ulong generation;
                if (context.TryGetTransform(out pose, out generation) && applied.TryTake(generation))
                {
                    ApplyPose(pose);
                }
                if (showPreview && Application.isEditor)
                {
                    UpdatePreview();
                }
            }
            catch (VrParityCalibrationFailedException)
            {
                // Reported by the next Poll through CalibrationFailed.
            }
            catch (Exception e)
            {
                Fail(e.Message);
            }
        }

        private void FeedVrPose(long now)
        {
            if (rig == null || centerEye == null)
            {
                return;
            }
            var worldFromRig = UnityConversions.WorldPose(rig);
            var rigFromCenterEye = UnityConversions.Relative(rig, centerEye);
            context.FeedVrPose(now, worldFromRig, rigFromCenterEye);
        }

        private void FeedWebCam(long exposureUs)
        {
            int w = webCam.width, h = webCam.height;
            if (sizeCheck == null)
            {
                sizeCheck = new FrameSizeCheck(cameraModel);
            }
            // WebCamTexture may deliver another size than requested: report it once, not per frame.
            var verdict = sizeCheck.Check(w, h);
            if (sizeCheck.ShouldReport)
            {
                if (verdict == FrameSizeVerdict.Mismatch)
                {
                    Debug.LogError("vrparity: " + sizeCheck.Message);
                    onFailed.Invoke(sizeCheck.Message);
                }
                else
                {
                    Debug.LogWarning("vrparity: " + sizeCheck.Message);
                }
            }
            if (sizeCheck.ModelChanged)
            {
                context.SetCamera(sizeCheck.Model);
            }
            if (verdict == FrameSizeVerdict.Mismatch)
            {
                return;
            }
            if (webCamPixels == null || webCamPixels.Length != w * h)
            {
                webCamPixels = new Color32[w * h];
            }
            webCam.GetPixels32(webCamPixels);
            webCamFrames++;
            // Color32[] rows are bottom-up: negative stride.
            context.FeedFrameBottomUpRgba32(webCamPixels, w, h, exposureUs);
        }

        /// <summary>FrameSource.Manual: feeds a readable RGBA32/BGRA32/RGB24/R8 texture taken at <paramref name="exposureUs"/>.</summary>
        public unsafe void FeedTexture(Texture2D texture, long exposureUs)
        {
            PixelFormat format;
            switch (texture.format)
            {
                case TextureFormat.RGBA32: format = PixelFormat.Rgba32; break;
                case TextureFormat.BGRA32: format = PixelFormat.Bgra32; break;
                case TextureFormat.RGB24: format = PixelFormat.Rgb24; break;
                case TextureFormat.R8: format = PixelFormat.Gray8; break;
                case TextureFormat.Alpha8: format = PixelFormat.Gray8; break;
                default: throw new ArgumentException("texture format " + texture.format + " is not supported: use RGBA32, BGRA32, RGB24 or R8");
            }
            FeedPixels(texture.GetRawTextureData<byte>(), texture.width, texture.height, format, exposureUs);
        }

        /// <summary>FrameSource.Manual: feeds bottom-up pixel rows (Unity's texture layout) from a NativeArray.</summary>
        public unsafe void FeedPixels(NativeArray<byte> pixels, int width, int height, PixelFormat format, long exposureUs)
        {
            var ptr = (IntPtr)NativeArrayUnsafeUtility.GetUnsafeReadOnlyPtr(pixels);
            int stride = -width * PixelFormats.BytesPerPixel(format);
            Context.FeedFrame(ptr, pixels.Length, width, height, stride, format, exposureUs);
        }

        private void ApplyPose(VrpPose worldFromRig)
        {
            if (rig != null)
            {
                rig.SetPositionAndRotation(UnityConversions.ToUnity(worldFromRig.position), UnityConversions.ToUnity(worldFromRig.rotation));
            }
        }

        /// <summary>Accepts the alignment as it is now: the watch learns it afresh (clears a drift alarm).</summary>
        public void AcceptDrift()
        {
            try
            {
                Context.ResetWatch();
            }
            catch (Exception e)
            {
                Debug.LogWarning("vrparity: could not reset the drift watch: " + e.Message);
            }
        }

        private void PollDrift()
        {
            if (watchEnabledInPlugin != watchDrift)
            {
                context.SetWatchEnabled(watchDrift);
                watchEnabledInPlugin = watchDrift;
            }
            DriftReport report;
            if (!drift.Poll(context, out report))
            {
                return;
            }
            if (report.recalibrate)
            {
                Debug.LogWarning("vrparity: drift: " + report.Describe());
            }
            else
            {
                Debug.Log("vrparity: " + report.Describe());
            }
            onDrift.Invoke(report);
            if (DriftMonitor.ShouldRecalibrate(report, recalibrateOnDrift, context.IsCalibrating))
            {
                Calibrate();
            }
        }

        private void OnNativeProgress(VrpStatusInfo status)
        {
            progress = status.progress;
            onProgress.Invoke(progress);
        }

        private void OnNativeSucceeded(VrpResult result)
        {
            progress = 1f;
            hasResult = true;
            staleness.Calibrated();
            // Subsystems started after OnEnable (XR initialised late) are watched from now on.
            WatchTrackingOrigin();
            lastResult = result;
            warnings = Quality.Warnings(result);
            string summary = Quality.Summary(result);
            Debug.Log("vrparity: calibrated, " + summary + "; " + Quality.Level(result));
            foreach (var w in warnings)
            {
                Debug.LogWarning("vrparity: " + w);
            }
            if (autoSave)
            {
                SaveCalibration();
            }
            onSucceeded.Invoke(summary);
        }

        private void OnNativeFinishedImprecise(VrpResult result)
        {
            progress = 1f;
            hasResult = true;
            lastResult = result;
            warnings = Quality.Warnings(result);
            string summary = Quality.Summary(result);
            Debug.LogWarning("vrparity: finished without reaching the precision targets, " + summary);
            foreach (var w in warnings)
            {
                Debug.LogWarning("vrparity: " + w);
            }
            onFinishedImprecise.Invoke(summary);
        }

        private void OnNativeFailed(string reason)
        {
            failureReason = context.StatusDetails.failure_reason;
            Fail(reason);
        }

        private void Fail(string reason)
        {
            lastFailure = reason;
            Debug.LogError("vrparity: calibration failed: " + reason);
            onFailed.Invoke(reason);
        }

        /// <summary>Redraws the preview only when a new frame or new detections arrived.</summary>
        private unsafe void UpdatePreview()
        {
            long ts;
            int n = Math.Min(context.GetDetections(detections, out ts), detections.Length);
            if (frameSource == FrameSource.WebCamTexture && webCamPixels != null && webCam != null)
            {
                if (!canvas.NeedsRedraw(webCamFrames, ts))
                {
                    return;
                }
                fixed (Color32* p = webCamPixels)
                {
                    canvas.CopyBottomUpRgba((IntPtr)p, webCam.width, webCam.height);
                }
            }
            else if (frameSource == FrameSource.RecordedSession && player != null && player.LastFrame != null)
            {
                if (!canvas.NeedsRedraw(player.FramesFed, ts))
                {
                    return;
                }
                var f = player.LastFrame;
                canvas.CopyTopDown(f.Pixels, f.Width, f.Height, f.Channels);
            }
            else
            {
                return;
            }
            canvas.DrawDetections(detections, n, tableMarkerId, headMarkerId);
            if (preview == null || preview.width != canvas.Width || preview.height != canvas.Height)
            {
                if (preview != null)
                {
                    Destroy(preview);
                }
                preview = new Texture2D(canvas.Width, canvas.Height, TextureFormat.RGBA32, false);
            }
            preview.SetPixelData(canvas.Pixels, 0);
            preview.Apply(false);
        }

        private void OnDisable()
        {
            Application.onBeforeRender -= OnBeforeRender;
            UnwatchTrackingOrigin();
            Release();
        }

        private void OnDestroy()
        {
            Release();
            if (preview != null)
            {
                Destroy(preview);
                preview = null;
            }
        }

        /// <summary>Stops the camera and the recording and destroys the native context (joining its worker thread).</summary>
        public void Release()
        {
            StopRecording();
            if (webCam != null)
            {
                webCam.Stop();
                webCam = null;
            }
            player = null;
            sizeCheck = null;
            if (context != null)
            {
                context.Dispose();
                context = null;
            }
            // The next context numbers its transforms from the start again.
            applied.Reset();
            live.Remove(this);
        }

        /// <summary>Releases every live context (application quit, leaving play mode, domain reload).</summary>
        public static void ReleaseAll()
        {
            foreach (var c in new List<VrParityCalibrator>(live))
            {
                if (c != null)
                {
                    c.Release();
                }
            }
            live.Clear();
        }

        [RuntimeInitializeOnLoadMethod]
        private static void HookQuit()
        {
            Application.quitting += ReleaseAll;
        }

#if UNITY_EDITOR
        [UnityEditor.InitializeOnLoadMethod]
        private static void HookEditor()
        {
            UnityEditor.AssemblyReloadEvents.beforeAssemblyReload += ReleaseAll;
            UnityEditor.EditorApplication.playModeStateChanged += state =>
            {
                if (state == UnityEditor.PlayModeStateChange.ExitingPlayMode)
                {
                    ReleaseAll();
                }
            };
        }
#endif

        private void OnDrawGizmos()
        {
            DrawMarker(tableMarker, tableMarkerSizeM);
            DrawMarker(headMarker, headMarkerSizeM);
        }

        /// <summary>The marker's outer square at its true size, and its axes (+Z into the printed face).</summary>
        private static void DrawMarker(Transform marker, float size)
        {
            if (marker == null)
            {
                return;
            }
            Vector3 o = marker.position;
            Vector3 x = marker.rotation * Vector3.right * (size * 0.5f);
            Vector3 y = marker.rotation * Vector3.up * (size * 0.5f);
            Vector3 z = marker.rotation * Vector3.forward * (size * 0.5f);
            Gizmos.color = Color.yellow;
            Gizmos.DrawLine(o - x - y, o + x - y);
            Gizmos.DrawLine(o + x - y, o + x + y);
            Gizmos.DrawLine(o + x + y, o - x + y);
            Gizmos.DrawLine(o - x + y, o - x - y);
            Gizmos.color = Color.red;
            Gizmos.DrawLine(o, o + x);
            Gizmos.color = Color.green;
            Gizmos.DrawLine(o, o + y);
            Gizmos.color = Color.blue;
            Gizmos.DrawLine(o, o + z);
        }
    }
}
