using System.Globalization;
using UnityEngine;
using UnityEngine.UI;
using VrParity.Unity;
#if VRPARITY_INPUT_SYSTEM
using UnityEngine.InputSystem;
#endif

namespace VrParity.Samples
{
    /// <summary>
    /// A world-space panel for the calibrator, usable with the headset on: Calibrate
    /// and Cancel buttons, a progress bar, the hint or the failure, and the quality
    /// summary. With the Input System package, a controller button (an
    /// InputActionReference, e.g. XRI's primary button) calibrates in a build too.
    /// </summary>
    [AddComponentMenu("vrparity/Samples/Calibration Panel")]
    public sealed class CalibrationPanel : MonoBehaviour
    {
        public VrParityCalibrator calibrator;
        public Button calibrateButton;
        public Button cancelButton;
        [Tooltip("Filled from 0 to 1 while samples are collected.")]
        public Slider progress;
        public Text status;
#if VRPARITY_INPUT_SYSTEM
        [Tooltip("A button action that starts a calibration (for example XRI RightHand/PrimaryButton).")]
        public InputActionReference calibrateAction;
#endif

        // Refreshed only when something changed: no string built per frame.
        private float shownProgress = -1f;
        private string shownText;

        private void OnEnable()
        {
            if (calibrateButton != null) calibrateButton.onClick.AddListener(Calibrate);
            if (cancelButton != null) cancelButton.onClick.AddListener(Cancel);
            if (calibrator != null)
            {
                calibrator.onSucceeded.AddListener(OnFinished);
                calibrator.onFailed.AddListener(OnFinished);
                calibrator.onStale.AddListener(OnFinished);
            }
#if VRPARITY_INPUT_SYSTEM
            if (calibrateAction != null)
            {
                calibrateAction.action.performed += OnCalibrateAction;
                calibrateAction.action.Enable();
            }
#endif
        }

        private void OnDisable()
        {
            if (calibrateButton != null) calibrateButton.onClick.RemoveListener(Calibrate);
            if (cancelButton != null) cancelButton.onClick.RemoveListener(Cancel);
            if (calibrator != null)
            {
                calibrator.onSucceeded.RemoveListener(OnFinished);
                calibrator.onFailed.RemoveListener(OnFinished);
                calibrator.onStale.RemoveListener(OnFinished);
            }
#if VRPARITY_INPUT_SYSTEM
            if (calibrateAction != null)
            {
                calibrateAction.action.performed -= OnCalibrateAction;
            }
#endif
        }

#if VRPARITY_INPUT_SYSTEM
        private void OnCalibrateAction(InputAction.CallbackContext context)
        {
            Calibrate();
        }
#endif

        public void Calibrate()
        {
            if (calibrator != null && !calibrator.IsCalibrating)
            {
                calibrator.Calibrate();
                Show(calibrator.Problems.Count > 0 ? string.Join("\n", calibrator.Problems.ToArray()) : "Hold still, looking at the camera...");
            }
        }

        public void Cancel()
        {
            if (calibrator != null)
            {
                calibrator.Cancel();
                Show("Cancelled.");
            }
        }

        private void OnFinished(string message)
        {
            if (calibrator == null)
            {
                return;
            }
            if (calibrator.IsStale)
            {
                Show(calibrator.StaleReason);
            }
            else if (calibrator.LastFailure.Length > 0)
            {
                Show("Failed: " + calibrator.LastFailure);
            }
            else
            {
                Show("Calibrated: " + message);
            }
        }

        private void Update()
        {
            if (calibrator == null)
            {
                return;
            }
            float p = calibrator.IsCalibrating ? calibrator.Progress : calibrator.HasResult ? 1f : 0f;
            if (progress != null && p != shownProgress)
            {
                shownProgress = p;
                progress.value = p;
                if (calibrator.IsCalibrating)
                {
                    string hint = calibrator.HintText;
                    Show(string.Format(CultureInfo.InvariantCulture, "Collecting samples {0:P0}{1}", p, hint.Length > 0 ? "\n" + hint : ""));
                }
            }
            if (cancelButton != null)
            {
                cancelButton.interactable = calibrator.IsCalibrating;
            }
        }

        private void Show(string text)
        {
            if (status != null && text != shownText)
            {
                shownText = text;
                status.text = text;
            }
        }
    }
}
