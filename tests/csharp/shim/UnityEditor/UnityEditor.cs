// SHIM, NOT UNITY: exactly the UnityEditor members the vrparity package uses,
// for the mcs compile check in scripts/test-csharp.sh. Nothing here runs.
using System;
using UnityEngine;

namespace UnityEditor
{
    public class Editor : UnityEngine.Object
    {
        public UnityEngine.Object target { get { return null; } }
        public virtual void OnInspectorGUI() { }
        public virtual bool RequiresConstantRepaint() { return false; }
        public bool DrawDefaultInspector() { return false; }
        public SerializedObject serializedObject { get { return null; } }
    }

    public sealed class SerializedObject
    {
        public SerializedProperty GetIterator() { return null; }
        public void Update() { }
        public bool ApplyModifiedProperties() { return false; }
    }

    public sealed class SerializedProperty
    {
        public string name { get { return ""; } }
        public bool NextVisible(bool enterChildren) { return false; }
    }

    [AttributeUsage(AttributeTargets.Class)]
    public sealed class CustomEditor : Attribute { public CustomEditor(Type inspectedType) { } }

    [AttributeUsage(AttributeTargets.Method)]
    public sealed class InitializeOnLoadMethodAttribute : Attribute { }

    [AttributeUsage(AttributeTargets.Method)]
    public sealed class MenuItem : Attribute { public MenuItem(string itemName) { } }

    public enum PlayModeStateChange { EnteredEditMode, ExitingEditMode, EnteredPlayMode, ExitingPlayMode }

    public static class EditorApplication
    {
        public static bool ExecuteMenuItem(string menuItemPath) { return false; }
        public static event Action<PlayModeStateChange> playModeStateChanged;
    }

    public static class AssemblyReloadEvents
    {
        public delegate void AssemblyReloadCallback();
        public static event AssemblyReloadCallback beforeAssemblyReload;
    }

    public enum MessageType { None, Info, Warning, Error }

    public sealed class GUIStyle { }

    public static class EditorStyles
    {
        public static GUIStyle boldLabel { get { return null; } }
    }

    public static class EditorGUILayout
    {
        public static void Space() { }
        public static void LabelField(string label, params GUILayoutOption[] options) { }
        public static void LabelField(string label, GUIStyle style, params GUILayoutOption[] options) { }
        public static void LabelField(string label, string label2, params GUILayoutOption[] options) { }
        public static void HelpBox(string message, MessageType type) { }
        public static void BeginHorizontal(params GUILayoutOption[] options) { }
        public static void EndHorizontal() { }
        public static string TextField(string label, string text, params GUILayoutOption[] options) { return text; }
        public static bool PropertyField(SerializedProperty property, bool includeChildren, params GUILayoutOption[] options) { return false; }
    }

    public static class EditorGUI
    {
        public static void ProgressBar(Rect position, float value, string text) { }
        public static void DrawPreviewTexture(Rect position, Texture image) { }
    }

    public static class EditorUtility
    {
        public static bool DisplayDialog(string title, string message, string ok) { return true; }
        public static void SetDirty(UnityEngine.Object target) { }
    }

    public static class Undo
    {
        public static T AddComponent<T>(GameObject gameObject) where T : Component { return null; }
        public static void RegisterCreatedObjectUndo(UnityEngine.Object objectToUndo, string name) { }
        public static void RecordObject(UnityEngine.Object objectToUndo, string name) { }
        public static void SetTransformParent(Transform transform, Transform newParent, string name) { }
        public static void SetCurrentGroupName(string name) { }
        public static int GetCurrentGroup() { return 0; }
        public static void CollapseUndoOperations(int groupIndex) { }
    }

    public static class Selection
    {
        public static GameObject activeGameObject { get; set; }
    }
}

namespace UnityEditor
{
    public static class AssetDatabase
    {
        public static string[] FindAssets(string filter) { return null; }
        public static string GUIDToAssetPath(string guid) { return null; }
        public static T LoadAssetAtPath<T>(string assetPath) where T : UnityEngine.Object { return null; }
        public static void CreateAsset(UnityEngine.Object asset, string path) { }
    }
}

namespace UnityEditor.SceneManagement
{
    public enum NewSceneSetup { EmptyScene = 0, DefaultGameObjects = 1 }

    public enum NewSceneMode { Single = 0, Additive = 1 }

    public static class EditorSceneManager
    {
        public static UnityEngine.SceneManagement.Scene NewScene(NewSceneSetup setup, NewSceneMode mode) { return default(UnityEngine.SceneManagement.Scene); }
        public static UnityEngine.SceneManagement.Scene GetActiveScene() { return default(UnityEngine.SceneManagement.Scene); }
        public static bool SaveScene(UnityEngine.SceneManagement.Scene scene, string dstScenePath) { return true; }
        public static bool SaveCurrentModifiedScenesIfUserWantsTo() { return true; }
    }
}
