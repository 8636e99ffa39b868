using System.Globalization;
using UnityEditor;
using UnityEngine;
using VrParity.Interop;
using VrParity.Unity;

namespace VrParity.Editor
{
    /// <summary>Calibrate and record buttons, progress bar and quality readout for <see cref="VrParityCalibrator"/>.</summary>
    [CustomEditor(typeof(VrParityCalibrator))]
    public sealed class VrParityCalibratorEditor : UnityEditor.Editor
    {
        private string recordFolder = "vrparity-session";

        public override bool RequiresConstantRepaint()
        {
            return Application.isPlaying;
        }

        public override void OnInspectorGUI()
        {
            var calibrator = (VrParityCalibrator)target;
            DrawFieldsOfTheSource(calibrator.frameSource);
            foreach (var problem in calibrator.Problems)
            {
                EditorGUILayout.HelpBox(problem, MessageType.Warning);
            }
            EditorGUILayout.Space();
            EditorGUILayout.LabelField("Calibration", EditorStyles.boldLabel);
            if (!Application.isPlaying)
            {
                EditorGUILayout.HelpBox("Enter play mode to calibrate or record.", MessageType.Info);
                return;
            }

            EditorGUILayout.BeginHorizontal();
            GUI.enabled = !calibrator.IsCalibrating;
            if (GUILayout.Button("Calibrate"))
            {
                calibrator.Calibrate();
            }
            GUI.enabled = calibrator.IsCalibrating;
            if (GUILayout.Button("Cancel"))
            {
                calibrator.Cancel();
            }
            GUI.enabled = true;
            EditorGUILayout.EndHorizontal();

            Rect bar = GUILayoutUtility.GetRect(18f, 18f);
            string label = calibrator.IsCalibrating
                ? string.Format(CultureInfo.InvariantCulture, "Collecting samples {0:P0}", calibrator.Progress)
                : calibrator.HasResult ? "Calibrated" : "Not calibrated";
            EditorGUI.ProgressBar(bar, calibrator.Progress, label);
            if (calibrator.IsCalibrating && calibrator.HintText.Length > 0)
            {
                EditorGUILayout.HelpBox(calibrator.HintText, MessageType.Info);
            }

            if (calibrator.IsStale)
            {
                EditorGUILayout.HelpBox(calibrator.StaleReason, MessageType.Warning);
            }
            if (calibrator.LastFailure.Length > 0)
            {
                string reason = calibrator.FailureReason == VrpFailureReason.None ? "" : " (" + calibrator.FailureReason + ")";
                EditorGUILayout.HelpBox(calibrator.LastFailure + reason, MessageType.Error);
            }

            DrawDriftWatch(calibrator);
            DrawHeadOffset(calibrator);

            EditorGUILayout.BeginHorizontal();
            if (GUILayout.Button("Save calibration"))
            {
                calibrator.SaveCalibration();
            }
            if (GUILayout.Button("Load calibration"))
            {
                calibrator.LoadCalibration();
            }
            EditorGUILayout.EndHorizontal();
            if (calibrator.HasResult)
            {
                var r = calibrator.LastResult;
                EditorGUILayout.LabelField("Residual (RMS)", string.Format(CultureInfo.InvariantCulture, "{0:F2} mm", r.position_residual_rms_mm));
                EditorGUILayout.LabelField("Head position", Quality.PositionInterval(r));
                EditorGUILayout.LabelField("Yaw", string.Format(CultureInfo.InvariantCulture, "{0} (spread {1:F3}°)", Quality.YawInterval(r), r.yaw_spread_deg));
                EditorGUILayout.LabelField("Precision", (r.warnings & VrpConstants.VRP_WARNING_PRECISION_NOT_REACHED) != 0 ? "not reached: finished without converging" : "targets met: converged");
                EditorGUILayout.LabelField("Discarded tilt", string.Format(CultureInfo.InvariantCulture, "{0:F2}°", r.discarded_tilt_deg));
                EditorGUILayout.LabelField("Floor tilt", string.Format(CultureInfo.InvariantCulture, "{0:F2}°", r.floor_tilt_deg));
                EditorGUILayout.LabelField("Samples", string.Format(CultureInfo.InvariantCulture, "{0} used, {1} rejected", r.samples_used, r.samples_rejected));
                foreach (var w in calibrator.Warnings)
                {
                    EditorGUILayout.HelpBox(w, MessageType.Warning);
                }
            }

            EditorGUILayout.Space();
            EditorGUILayout.LabelField("Session recording", EditorStyles.boldLabel);
            recordFolder = EditorGUILayout.TextField("Folder", recordFolder);
            if (calibrator.IsRecording)
            {
                if (GUILayout.Button("Stop recording"))
                {
                    calibrator.StopRecording();
                }
            }
            else if (GUILayout.Button("Record a session"))
            {
                calibrator.StartRecording(recordFolder);
            }

            if (calibrator.PreviewTexture != null)
            {
                EditorGUILayout.Space();
                EditorGUILayout.LabelField("Camera preview (detections outlined)", EditorStyles.boldLabel);
                Rect r = GUILayoutUtility.GetAspectRect((float)calibrator.PreviewTexture.width / calibrator.PreviewTexture.height);
                EditorGUI.DrawPreviewTexture(r, calibrator.PreviewTexture);
            }
        }

        /// <summary>The default inspector without the fields the chosen frame source does not use.</summary>
        private void DrawFieldsOfTheSource(FrameSource source)
        {
            serializedObject.Update();
            var property = serializedObject.GetIterator();
            bool enterChildren = true;
            while (property.NextVisible(enterChildren))
            {
                enterChildren = false;
                if (property.name == "m_Script" || !FrameSourceFields.Shows(source, property.name))
                {
                    continue;
                }
                EditorGUILayout.PropertyField(property, true);
            }
            serializedObject.ApplyModifiedProperties();
        }

        /// <summary>The drift watch: state, the live residual, the latest detection, and "Accept alignment".</summary>
        private static void DrawDriftWatch(VrParityCalibrator calibrator)
        {
            EditorGUILayout.Space();
            EditorGUILayout.LabelField("Drift watch", EditorStyles.boldLabel);
            var s = calibrator.Drift.Status;
            EditorGUILayout.LabelField("State", VrParity.DriftMonitor.StateText(s));
            EditorGUILayout.LabelField("Residual", VrParity.DriftMonitor.ResidualText(s));
            if (s.detections > 0)
            {
                var r = VrParity.DriftReport.From(s);
                EditorGUILayout.HelpBox(r.Describe(), r.recalibrate ? MessageType.Warning : MessageType.Info);
            }
            GUI.enabled = calibrator.HasResult && calibrator.watchDrift;
            if (GUILayout.Button("Accept alignment (reset the watch)"))
            {
                calibrator.AcceptDrift();
            }
            GUI.enabled = true;
        }

        /// <summary>"Measure head-marker offset": guidance, button, progress and outcome.</summary>
        private static void DrawHeadOffset(VrParityCalibrator calibrator)
        {
            EditorGUILayout.Space();
            EditorGUILayout.LabelField("Head-marker offset", EditorStyles.boldLabel);
            var procedure = calibrator.HeadOffset;
            EditorGUILayout.HelpBox(VrParity.HeadOffsetMeasurement.Guidance, MessageType.None);
            EditorGUILayout.BeginHorizontal();
            GUI.enabled = !procedure.IsRunning && !calibrator.IsCalibrating;
            if (GUILayout.Button("Measure head-marker offset"))
            {
                calibrator.MeasureHeadOffset();
            }
            GUI.enabled = procedure.IsRunning;
            if (GUILayout.Button("Cancel"))
            {
                calibrator.CancelHeadOffset();
            }
            GUI.enabled = true;
            EditorGUILayout.EndHorizontal();
            if (procedure.IsRunning || procedure.Text.Length > 0)
            {
                Rect bar = GUILayoutUtility.GetRect(18f, 18f);
                string label = procedure.IsRunning
                    ? string.Format(CultureInfo.InvariantCulture, "Turning and nodding {0:P0}", procedure.Progress)
                    : "Finished";
                EditorGUI.ProgressBar(bar, procedure.Progress, label);
                EditorGUILayout.HelpBox(procedure.Text, MessageType.Info);
            }
        }
    }
}
