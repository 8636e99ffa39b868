using UnityEditor;
using UnityEditor.SceneManagement;
using UnityEngine;
using UnityEngine.UI;
using VrParity.Unity;

namespace VrParity.Samples
{
    /// <summary>
    /// Tools > vrparity > Create Sample Scene: a scene a lab can open and calibrate in.
    /// An XR Origin (XR Interaction Toolkit's, when installed; otherwise an XR
    /// Origin-shaped hierarchy, with a warning), a table twin with the table marker on
    /// it, the head marker under the camera (Create Calibration Setup), both markers
    /// textured with the sample's marker images (made by `vrparity markers`), and a
    /// world-space panel with Calibrate / Cancel / progress / quality. Built by code so
    /// that it uses the project's own XR Origin prefab and render pipeline.
    /// </summary>
    public static class VrParitySampleScene
    {
        private const string ScenePath = "Assets/VrParity Sample.unity";

        [MenuItem("Tools/vrparity/Create Sample Scene")]
        public static void Create()
        {
            if (!EditorSceneManager.SaveCurrentModifiedScenesIfUserWantsTo())
            {
                return;
            }
            EditorSceneManager.NewScene(NewSceneSetup.DefaultGameObjects, NewSceneMode.Single);
            DestroyDefaultCamera();
            if (!EditorApplication.ExecuteMenuItem("GameObject/XR/XR Origin (VR)"))
            {
                Debug.LogWarning("vrparity: XR Interaction Toolkit not installed: the sample gets a plain 'XR Origin' hierarchy. " +
                                 "Install com.unity.xr.interaction.toolkit (or put your own rig in) and run Create Calibration Setup again.");
                PlainOrigin();
            }

            // The table twin: 0.75 m high, its top centre 0.5 m in front of the origin.
            GameObject table = GameObject.CreatePrimitive(PrimitiveType.Cube);
            table.name = "Table twin";
            table.transform.position = new Vector3(0f, 0.73f, 0.5f);
            table.transform.localScale = new Vector3(1.2f, 0.04f, 0.8f);

            VrParitySetup.Create();
            var calibrator = Object.FindObjectOfType<VrParityCalibrator>();
            if (calibrator == null)
            {
                return;
            }
            calibrator.frameSource = FrameSource.WebCamTexture;
            Texture(calibrator.tableMarker, "vrparity-marker-id0");
            Texture(calibrator.headMarker, "vrparity-marker-id1");
            Panel(calibrator);
            EditorSceneManager.SaveScene(EditorSceneManager.GetActiveScene(), ScenePath);
            Debug.Log("vrparity: sample scene saved to " + ScenePath + ". Move 'VrParity Table Marker' to where the printed marker lies on the real table.");
        }

        private static void DestroyDefaultCamera()
        {
            Camera cam = Camera.main;
            if (cam != null)
            {
                Object.DestroyImmediate(cam.gameObject);
            }
        }

        /// <summary>XR Origin > Camera Offset > Main Camera, as XR Core Utils lays it out (without its component).</summary>
        private static void PlainOrigin()
        {
            var origin = new GameObject("XR Origin");
            var offset = new GameObject("Camera Offset");
            offset.transform.SetParent(origin.transform, false);
            var eye = new GameObject("Main Camera", typeof(Camera));
            eye.tag = "MainCamera";
            eye.transform.SetParent(offset.transform, false);
            eye.transform.localPosition = new Vector3(0f, 1.6f, 0f);
        }

        private static void Texture(Transform marker, string image)
        {
            string[] found = AssetDatabase.FindAssets(image + " t:Texture2D");
            if (marker == null || found.Length == 0)
            {
                Debug.LogWarning("vrparity: marker image " + image + " not found (import the sample again)");
                return;
            }
            var texture = AssetDatabase.LoadAssetAtPath<Texture2D>(AssetDatabase.GUIDToAssetPath(found[0]));
            Shader shader = Shader.Find("Universal Render Pipeline/Unlit") ?? Shader.Find("Unlit/Texture");
            var material = new Material(shader) { mainTexture = texture, name = image };
            AssetDatabase.CreateAsset(material, "Assets/" + image + ".mat");
            marker.GetComponent<Renderer>().sharedMaterial = material;
        }

        /// <summary>A world-space canvas 1 m in front of the origin, at eye height.</summary>
        private static void Panel(VrParityCalibrator calibrator)
        {
            var canvasObject = new GameObject("VrParity Panel", typeof(RectTransform), typeof(Canvas), typeof(CanvasScaler), typeof(GraphicRaycaster));
            var canvas = canvasObject.GetComponent<Canvas>();
            canvas.renderMode = RenderMode.WorldSpace;
            var rect = canvasObject.GetComponent<RectTransform>();
            rect.sizeDelta = new Vector2(600f, 400f);
            rect.localScale = new Vector3(0.001f, 0.001f, 0.001f);
            rect.position = new Vector3(0.6f, 1.4f, 1.0f);

            var panel = canvasObject.AddComponent<CalibrationPanel>();
            panel.calibrator = calibrator;
            panel.calibrateButton = MakeButton(canvasObject.transform, "Calibrate", new Vector2(-150f, 120f));
            panel.cancelButton = MakeButton(canvasObject.transform, "Cancel", new Vector2(150f, 120f));
            panel.progress = DefaultControls.CreateSlider(new DefaultControls.Resources()).GetComponent<Slider>();
            panel.progress.transform.SetParent(canvasObject.transform, false);
            panel.progress.interactable = false;
            panel.status = DefaultControls.CreateText(new DefaultControls.Resources()).GetComponent<Text>();
            panel.status.transform.SetParent(canvasObject.transform, false);
            panel.status.rectTransform.sizeDelta = new Vector2(560f, 200f);
            panel.status.rectTransform.anchoredPosition = new Vector2(0f, -80f);
            panel.status.text = "Press Calibrate (or the controller's button) with both markers in view.";
            Undo.RegisterCreatedObjectUndo(canvasObject, "Create vrparity panel");
        }

        private static Button MakeButton(Transform parent, string label, Vector2 position)
        {
            GameObject go = DefaultControls.CreateButton(new DefaultControls.Resources());
            go.name = label;
            go.transform.SetParent(parent, false);
            go.GetComponent<RectTransform>().anchoredPosition = position;
            go.GetComponentInChildren<Text>().text = label;
            return go.GetComponent<Button>();
        }
    }
}
