using UnityEditor;
using UnityEngine;
using VrParity.Unity;

namespace VrParity.Samples
{
    /// <summary>
    /// Tools > vrparity > Create Calibration Setup: adds the virtual head marker under
    /// the main camera, a virtual table marker, and a VrParityCalibrator on the rig
    /// (the XR Origin, OVRCameraRig's TrackingSpace, or else the camera's parent),
    /// wired together, as one undoable step. Move the table marker onto the virtual
    /// table afterwards, where the printed one lies on the real table.
    /// </summary>
    public static class VrParitySetup
    {
        [MenuItem("Tools/vrparity/Create Calibration Setup")]
        public static void Create()
        {
            Camera eye = Camera.main;
            if (eye == null)
            {
                EditorUtility.DisplayDialog("vrparity", "Needs a Main Camera (the centre eye) under a rig (XR Origin / OVRCameraRig).", "OK");
                return;
            }
            RigKind kind;
            Transform rig = RigFinder.Find(eye.transform, out kind);
            string warning = RigChoice.Warning(kind, rig == null ? "" : rig.name);
            if (rig == null)
            {
                EditorUtility.DisplayDialog("vrparity", warning, "OK");
                return;
            }
            if (warning.Length > 0)
            {
                Debug.LogWarning("vrparity: " + warning);
            }

            Undo.SetCurrentGroupName("Create vrparity calibration setup");
            int group = Undo.GetCurrentGroup();

            // DESIGN §1 default: 3 cm above and 7 cm in front of the eyes, printed face looking forward,
            // so +Z (into the printed face) points back at the eyes: 180° about +Y.
            GameObject head = Marker("VrParity Head Marker", 0.08f);
            Undo.SetTransformParent(head.transform, eye.transform, "Parent head marker");
            head.transform.localPosition = new Vector3(0f, 0.03f, 0.07f);
            head.transform.localRotation = Quaternion.Euler(0f, 180f, 0f);

            // Lying face up on a table 0.75 m high: +Z into the printed face points down.
            GameObject table = Marker("VrParity Table Marker", 0.15f);
            table.transform.position = new Vector3(0f, 0.75f, 0.5f);
            table.transform.rotation = Quaternion.Euler(90f, 0f, 0f);

            VrParityCalibrator calibrator = rig.gameObject.GetComponent<VrParityCalibrator>();
            if (calibrator == null)
            {
                calibrator = Undo.AddComponent<VrParityCalibrator>(rig.gameObject);
            }
            else
            {
                Undo.RecordObject(calibrator, "Wire vrparity calibrator");
            }
            calibrator.rig = rig;
            calibrator.centerEye = eye.transform;
            calibrator.headMarker = head.transform;
            calibrator.tableMarker = table.transform;
            calibrator.headMarkerSizeM = 0.08f;
            calibrator.tableMarkerSizeM = 0.15f;
            EditorUtility.SetDirty(calibrator);
            Undo.CollapseUndoOperations(group);
            Selection.activeGameObject = table;
        }

        private static GameObject Marker(string name, float size)
        {
            GameObject quad = GameObject.CreatePrimitive(PrimitiveType.Quad);
            quad.name = name;
            Object.DestroyImmediate(quad.GetComponent<Collider>());
            quad.transform.localScale = new Vector3(size, size, 1f);
            Undo.RegisterCreatedObjectUndo(quad, "Create " + name);
            return quad;
        }
    }
}
