using System;
using System.Collections.Generic;
using VrParity.Interop;

namespace VrParity
{
    /// <summary>Where the camera frames come from (the calibrator component's choice).</summary>
    public enum FrameSource
    {
        /// <summary>Unity's WebCamTexture (a UVC camera such as the D435i's colour stream).</summary>
        WebCamTexture,
        /// <summary>A recorded session folder (session.json, frames.csv, vr_poses.csv), with its own VR poses.</summary>
        RecordedSession,
        /// <summary>Your code calls FeedTexture / FeedPixels (for example from a RealSense SDK texture).</summary>
        Manual,
        /// <summary>A camera opened by the plugin itself on its own thread (needs a plugin built with the realsense or uvc feature).</summary>
        PluginCamera,
    }

    /// <summary>The calibration methods by name; the values of <c>VRP_METHOD_*</c>.</summary>
    public enum CalibrationMethod
    {
        /// <summary>Restricts the correction to a yaw about world +Y: the floor never tilts (the default).</summary>
        WorldYaw = (int)VrpConstants.VRP_METHOD_WORLD_YAW,
        /// <summary>The source paper's formula, kept for comparison: tilts the floor when the head is pitched.</summary>
        Paper = (int)VrpConstants.VRP_METHOD_PAPER,
        /// <summary>No restriction: diagnostics only.</summary>
        Full = (int)VrpConstants.VRP_METHOD_FULL,
    }

    /// <summary>
    /// Which timestamp correction applies to a source. The plugin pairs a frame
    /// stamped t with the VR pose at t - <c>camera_latency_us</c>; sources whose frames
    /// the component stamps itself subtract the latency at once instead, so that a
    /// recording made from them holds exposure times (what replay expects).
    /// </summary>
    public struct LatencyPlan
    {
        /// <summary>Subtracted from the arrival time before the frame is fed (µs).</summary>
        public long SubtractUs;
        /// <summary>Put in the session settings' <c>camera_latency_us</c> (µs).</summary>
        public long SettingsUs;

        public static LatencyPlan For(FrameSource source, float latencyMs)
        {
            long us = (long)Math.Round(Math.Max(0.0, latencyMs) * 1000.0);
            switch (source)
            {
                case FrameSource.WebCamTexture: return new LatencyPlan { SubtractUs = us };
                // The plugin stamps its own frames on arrival.
                case FrameSource.PluginCamera: return new LatencyPlan { SettingsUs = us };
                // Recorded frames are already stamped with their exposure; Manual callers pass the exposure time.
                default: return new LatencyPlan();
            }
        }

        /// <summary>Session settings with this plan's latency.</summary>
        public VrpSessionSettings ApplyTo(VrpSessionSettings settings)
        {
            settings.camera_latency_us = SettingsUs;
            return settings;
        }
    }

    /// <summary>
    /// The transform generation applied to the rig. A new native context numbers its
    /// transforms from the start again: <see cref="Reset"/> when the context goes.
    /// </summary>
    public sealed class AppliedGeneration
    {
        private ulong applied;
        private bool any;

        /// <summary>True once for each new generation (the pose is to be applied).</summary>
        public bool TryTake(ulong generation)
        {
            if (any && generation == applied)
            {
                return false;
            }
            applied = generation;
            any = true;
            return true;
        }

        public void Reset()
        {
            any = false;
            applied = 0;
        }
    }

    /// <summary>What to do with a frame whose size differs from the camera model's.</summary>
    public enum FrameSizeVerdict
    {
        /// <summary>Same size as the model: feed it.</summary>
        Match,
        /// <summary>Same aspect ratio: the intrinsics were scaled to the frame (<see cref="FrameSizeCheck.Model"/>).</summary>
        Scaled,
        /// <summary>Another aspect ratio: the intrinsics cannot be derived; skip the frame.</summary>
        Mismatch,
    }

    /// <summary>
    /// A camera (WebCamTexture in particular) may deliver another size than asked for.
    /// Frames of the same aspect ratio are used with intrinsics scaled to them; others are
    /// skipped. Each new size is reported once (<see cref="ShouldReport"/>), not per frame.
    /// </summary>
    public sealed class FrameSizeCheck
    {
        private CameraModel configured;
        private int lastWidth = -1, lastHeight = -1;
        private FrameSizeVerdict lastVerdict;

        /// <summary>The model to give the plugin for the current frame size.</summary>
        public CameraModel Model { get; private set; }
        /// <summary>True on the first frame of a new size other than the model's.</summary>
        public bool ShouldReport { get; private set; }
        /// <summary>True when <see cref="Model"/> changed with the last frame (call SetCamera).</summary>
        public bool ModelChanged { get; private set; }
        /// <summary>What happened and what to do, for the log.</summary>
        public string Message { get; private set; }

        public FrameSizeCheck(CameraModel model)
        {
            Reset(model);
        }

        public void Reset(CameraModel model)
        {
            configured = model.Clone();
            Model = configured;
            lastWidth = lastHeight = -1;
            Message = "";
        }

        public FrameSizeVerdict Check(int width, int height)
        {
            ShouldReport = false;
            ModelChanged = false;
            if (width == lastWidth && height == lastHeight)
            {
                return lastVerdict;
            }
            lastWidth = width;
            lastHeight = height;
            var previous = Model;
            if (width == configured.width && height == configured.height)
            {
                Model = configured;
                lastVerdict = FrameSizeVerdict.Match;
                Message = "";
            }
            else if ((long)width * configured.height == (long)height * configured.width)
            {
                Model = configured.ScaledTo(width, height);
                lastVerdict = FrameSizeVerdict.Scaled;
                ShouldReport = true;
                Message = string.Format(
                    "the camera delivers {0}x{1} frames, the camera model is for {2}x{3}: same aspect ratio, the intrinsics are scaled to the frames. " +
                    "For the best accuracy enter the intrinsics at {0}x{1} (rs-enumerate-devices -c).",
                    width, height, configured.width, configured.height);
            }
            else
            {
                lastVerdict = FrameSizeVerdict.Mismatch;
                ShouldReport = true;
                Message = string.Format(
                    "the camera delivers {0}x{1} frames, the camera model is for {2}x{3} (another aspect ratio): frames are skipped. " +
                    "Set the Camera Model to the camera's intrinsics at {0}x{1}, or pick a camera mode of {2}x{3}.",
                    width, height, configured.width, configured.height);
            }
            ModelChanged = !ReferenceEquals(previous, Model);
            return lastVerdict;
        }
    }

    /// <summary>
    /// A calibration is only valid for the tracking origin it was made in. After a
    /// recenter or a tracking-origin change the rig is left where it is and the result
    /// is marked stale until the next calibration.
    /// </summary>
    public sealed class CalibrationStaleness
    {
        public bool IsStale { get; private set; }
        public string Reason { get; private set; }

        public CalibrationStaleness()
        {
            Reason = "";
        }

        /// <summary>The tracking origin changed. True if this made a valid result stale (warn once).</summary>
        public bool TrackingOriginChanged(bool hasResult, string what)
        {
            if (!hasResult || IsStale)
            {
                return false;
            }
            IsStale = true;
            Reason = what + ": the calibration was made in the previous tracking space; calibrate again";
            return true;
        }

        /// <summary>A new calibration (or a loaded one) is in place.</summary>
        public void Calibrated()
        {
            IsStale = false;
            Reason = "";
        }
    }

    /// <summary>What the calibrator needs before it can calibrate, as messages naming the field to set.</summary>
    public static class CalibratorChecks
    {
        public static List<string> Problems(bool hasRig, bool hasCenterEye, bool hasHeadMarker, bool hasTableMarker,
            FrameSource source, string recordedSessionFolder, string pluginCameraSource)
        {
            var p = new List<string>();
            if (!hasRig) p.Add("Rig is not set: drag the XR Origin (or OVRCameraRig's TrackingSpace) onto it.");
            if (!hasCenterEye) p.Add("Center Eye is not set: drag the main camera (CenterEyeAnchor) onto it.");
            if (!hasHeadMarker) p.Add("Head Marker is not set: a Quad child of the centre eye where the printed marker sits on the headset.");
            if (!hasTableMarker) p.Add("Table Marker is not set: a Quad on the virtual table where the printed marker lies on the real one.");
            if (source == FrameSource.RecordedSession && string.IsNullOrEmpty(recordedSessionFolder))
            {
                p.Add("Recorded Session Folder is empty: the folder with session.json, frames.csv and vr_poses.csv.");
            }
            if (source == FrameSource.PluginCamera && string.IsNullOrEmpty(pluginCameraSource))
            {
                p.Add("Plugin Camera Source is empty: realsense, realsense:SERIAL, uvc:0, video:PATH or recording:PATH " +
                      "(the default plugin build has none: build it with --features realsense or uvc).");
            }
            return p;
        }
    }

    /// <summary>Which of the calibrator's source-specific fields apply to a frame source (the inspector shows only those).</summary>
    public static class FrameSourceFields
    {
        private static readonly string[] WebCam = { "cameraModel", "webCamDevice", "cameraLatencyMs" };
        private static readonly string[] Recorded = { "recordedSessionFolder" };
        private static readonly string[] Manual = { "cameraModel" };
        private static readonly string[] Plugin = { "cameraModel", "pluginCameraSource", "cameraLatencyMs" };

        /// <summary>Every source-specific field.</summary>
        public static readonly string[] All = { "cameraModel", "webCamDevice", "cameraLatencyMs", "recordedSessionFolder", "pluginCameraSource" };

        public static string[] For(FrameSource source)
        {
            switch (source)
            {
                case FrameSource.WebCamTexture: return WebCam;
                case FrameSource.RecordedSession: return Recorded;
                case FrameSource.Manual: return Manual;
                default: return Plugin;
            }
        }

        /// <summary>False for a source-specific field the source does not use; true for every other field.</summary>
        public static bool Shows(FrameSource source, string field)
        {
            return Array.IndexOf(All, field) < 0 || Array.IndexOf(For(source), field) >= 0;
        }
    }

    /// <summary>What kind of rig the setup found above the camera.</summary>
    public enum RigKind
    {
        /// <summary>Unity.XR.CoreUtils.XROrigin: its own transform (not Camera Offset, which XROrigin rewrites).</summary>
        XROrigin,
        /// <summary>Meta's OVRCameraRig: its TrackingSpace.</summary>
        OvrCameraRig,
        /// <summary>Anything else: the camera's parent, with a warning.</summary>
        CameraParent,
        /// <summary>The camera has no parent: nothing to move.</summary>
        None,
    }

    /// <summary>
    /// Picks the transform a calibration moves from the camera's ancestors, by the
    /// full type names of their components (no reference to XR Core Utils or the
    /// Meta SDK needed).
    /// </summary>
    public static class RigChoice
    {
        public const string XROriginType = "Unity.XR.CoreUtils.XROrigin";
        public const string OvrCameraRigType = "OVRCameraRig";

        /// <summary>
        /// <paramref name="ancestors"/>[0] is the camera's parent, [1] its parent and so on,
        /// each with the full type names of its components. Returns the index of the
        /// transform to move (-1 for none) and its kind.
        /// </summary>
        public static int Choose(IList<string[]> ancestors, out RigKind kind)
        {
            for (int i = 0; i < ancestors.Count; i++)
            {
                if (Array.IndexOf(ancestors[i], XROriginType) >= 0)
                {
                    kind = RigKind.XROrigin;
                    return i;
                }
                // OVRCameraRig > TrackingSpace > CenterEyeAnchor: the child on the camera's path.
                if (Array.IndexOf(ancestors[i], OvrCameraRigType) >= 0 && i > 0)
                {
                    kind = RigKind.OvrCameraRig;
                    return i - 1;
                }
            }
            kind = ancestors.Count > 0 ? RigKind.CameraParent : RigKind.None;
            return ancestors.Count > 0 ? 0 : -1;
        }

        /// <summary>The warning for a rig picked without XR Origin or OVRCameraRig; empty otherwise.</summary>
        public static string Warning(RigKind kind, string rigName)
        {
            switch (kind)
            {
                case RigKind.CameraParent:
                    return "no XR Origin or OVRCameraRig above the main camera: using its parent '" + rigName +
                           "' as the rig. Check that nothing else (a tracking-origin script) moves that transform.";
                case RigKind.None:
                    return "the main camera has no parent: put it under an XR Origin (or a rig transform) first.";
                default:
                    return "";
            }
        }
    }
}
