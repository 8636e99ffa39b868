// SHIM, NOT UNITY: a minimal stand-in for exactly the UnityEngine members the
// vrparity components and editor code use, so scripts/test-csharp.sh can
// compile-check them with mcs (a typo or type error fails CI). Nothing here
// runs; bodies are placeholders. Add a member only when the package uses it,
// with Unity's real signature.
using System;

namespace UnityEngine
{
    public class Object
    {
        public string name { get; set; }
        public static void Destroy(Object obj) { }
        public static void DestroyImmediate(Object obj) { }
        public static T FindObjectOfType<T>() where T : Object { return null; }
        public static implicit operator bool(Object exists) { return exists != null; }
    }

    public class Component : Object
    {
        public Transform transform { get { return null; } }
        public GameObject gameObject { get { return null; } }
        public Component[] GetComponents(Type type) { return null; }
        public T GetComponent<T>() { return default(T); }
    }

    public class Behaviour : Component { }

    public class MonoBehaviour : Behaviour { }

    public sealed class GameObject : Object
    {
        public GameObject(string name) { }
        public GameObject(string name, params Type[] components) { }
        public Transform transform { get { return null; } }
        public string tag { get; set; }
        public T GetComponent<T>() { return default(T); }
        public T GetComponentInChildren<T>() { return default(T); }
        public T AddComponent<T>() where T : Component { return null; }
        public static GameObject CreatePrimitive(PrimitiveType type) { return null; }
    }

    public enum PrimitiveType { Sphere = 0, Capsule = 1, Cylinder = 2, Cube = 3, Plane = 4, Quad = 5 }

    public class Collider : Component { }

    public class Renderer : Component
    {
        public Material sharedMaterial { get; set; }
    }

    public sealed class Shader : Object
    {
        public static Shader Find(string name) { return null; }
    }

    public class Material : Object
    {
        public Material(Shader shader) { }
        public Texture mainTexture { get; set; }
    }

    public sealed class RectTransform : Transform
    {
        public Vector2 sizeDelta { get; set; }
        public Vector2 anchoredPosition { get; set; }
    }

    public enum RenderMode { ScreenSpaceOverlay = 0, ScreenSpaceCamera = 1, WorldSpace = 2 }

    public sealed class Canvas : Behaviour
    {
        public RenderMode renderMode { get; set; }
    }

    public struct Vector2
    {
        public float x;
        public float y;
        public Vector2(float x, float y) { this.x = x; this.y = y; }
    }

    public class Transform : Component
    {
        public Vector3 position { get; set; }
        public Quaternion rotation { get; set; }
        public Vector3 localPosition { get; set; }
        public Quaternion localRotation { get; set; }
        public Vector3 localScale { get; set; }
        public Transform parent { get; set; }
        public void SetPositionAndRotation(Vector3 position, Quaternion rotation) { }
        public void SetParent(Transform parent, bool worldPositionStays) { }
    }

    public sealed class Camera : Behaviour
    {
        public static Camera main { get { return null; } }
    }

    public struct Vector3
    {
        public float x;
        public float y;
        public float z;
        public Vector3(float x, float y, float z) { this.x = x; this.y = y; this.z = z; }
        public static Vector3 right { get { return new Vector3(1, 0, 0); } }
        public static Vector3 up { get { return new Vector3(0, 1, 0); } }
        public static Vector3 forward { get { return new Vector3(0, 0, 1); } }
        public static Vector3 operator +(Vector3 a, Vector3 b) { return a; }
        public static Vector3 operator -(Vector3 a, Vector3 b) { return a; }
        public static Vector3 operator *(Vector3 a, float d) { return a; }
    }

    public struct Quaternion
    {
        public float x;
        public float y;
        public float z;
        public float w;
        public Quaternion(float x, float y, float z, float w) { this.x = x; this.y = y; this.z = z; this.w = w; }
        public static Quaternion Inverse(Quaternion rotation) { return rotation; }
        public static Quaternion Euler(float x, float y, float z) { return default(Quaternion); }
        public static Quaternion operator *(Quaternion lhs, Quaternion rhs) { return lhs; }
        public static Vector3 operator *(Quaternion rotation, Vector3 point) { return point; }
    }

    public struct Color
    {
        public float r;
        public float g;
        public float b;
        public float a;
        public static Color red { get { return default(Color); } }
        public static Color green { get { return default(Color); } }
        public static Color blue { get { return default(Color); } }
        public static Color yellow { get { return default(Color); } }
    }

    public struct Color32
    {
        public byte r;
        public byte g;
        public byte b;
        public byte a;
        public Color32(byte r, byte g, byte b, byte a) { this.r = r; this.g = g; this.b = b; this.a = a; }
    }

    public sealed class Gizmos
    {
        public static Color color { get; set; }
        public static void DrawLine(Vector3 from, Vector3 to) { }
    }

    public struct Rect { }

    public enum TextureFormat { Alpha8 = 1, RGB24 = 3, RGBA32 = 4, BGRA32 = 14, R8 = 63 }

    public class Texture : Object
    {
        public virtual int width { get; set; }
        public virtual int height { get; set; }
    }

    public sealed class Texture2D : Texture
    {
        public Texture2D(int width, int height, TextureFormat textureFormat, bool mipChain) { }
        public TextureFormat format { get { return TextureFormat.RGBA32; } }
        public void SetPixels32(Color32[] colors) { }
        public void SetPixelData<T>(T[] data, int mipLevel, int sourceDataStartIndex = 0) { }
        public void Apply(bool updateMipmaps) { }
        public Unity.Collections.NativeArray<T> GetRawTextureData<T>() where T : struct { return default(Unity.Collections.NativeArray<T>); }
    }

    public sealed class WebCamTexture : Texture
    {
        public WebCamTexture(string deviceName, int requestedWidth, int requestedHeight, int requestedFPS) { }
        public bool isPlaying { get { return false; } }
        public bool didUpdateThisFrame { get { return false; } }
        public void Play() { }
        public void Stop() { }
        public Color32[] GetPixels32(Color32[] colors) { return colors; }
    }

    public static class Debug
    {
        public static void Log(object message) { }
        public static void LogWarning(object message) { }
        public static void LogError(object message) { }
    }

    public static class Application
    {
        public static string persistentDataPath { get { return ""; } }
        public static bool isPlaying { get { return false; } }
        public static bool isEditor { get { return false; } }
        public static event Action quitting;
        public static event Events.UnityAction onBeforeRender;
    }

    public static class GUI
    {
        public static bool enabled { get; set; }
    }

    public sealed class GUILayoutOption { }

    public static class GUILayout
    {
        public static bool Button(string text, params GUILayoutOption[] options) { return false; }
    }

    public static class GUILayoutUtility
    {
        public static Rect GetRect(float width, float height) { return default(Rect); }
        public static Rect GetAspectRect(float aspect) { return default(Rect); }
    }

    [AttributeUsage(AttributeTargets.Field)]
    public sealed class HeaderAttribute : Attribute { public HeaderAttribute(string header) { } }

    [AttributeUsage(AttributeTargets.Field)]
    public sealed class TooltipAttribute : Attribute { public TooltipAttribute(string tooltip) { } }

    [AttributeUsage(AttributeTargets.Class)]
    public sealed class DisallowMultipleComponent : Attribute { }

    [AttributeUsage(AttributeTargets.Class)]
    public sealed class AddComponentMenu : Attribute { public AddComponentMenu(string menuName) { } }

    [AttributeUsage(AttributeTargets.Method)]
    public sealed class RuntimeInitializeOnLoadMethodAttribute : Attribute { }

    public interface ISubsystem { }

    public static class SubsystemManager
    {
        public static void GetSubsystems<T>(System.Collections.Generic.List<T> subsystems) where T : ISubsystem { }
    }
}

namespace UnityEngine.XR
{
    public class XRInputSubsystem : ISubsystem
    {
        public event Action<XRInputSubsystem> trackingOriginUpdated;
    }
}

namespace UnityEngine.Events
{
    public delegate void UnityAction();

    public abstract class UnityEventBase { }

    public delegate void UnityAction<T0>(T0 arg0);

    public class UnityEvent : UnityEventBase
    {
        public void AddListener(UnityAction call) { }
        public void RemoveListener(UnityAction call) { }
        public void Invoke() { }
    }

    public abstract class UnityEvent<T0> : UnityEventBase
    {
        public void Invoke(T0 arg0) { }
        public void AddListener(UnityAction<T0> call) { }
        public void RemoveListener(UnityAction<T0> call) { }
    }
}

namespace Unity.Collections
{
    public struct NativeArray<T> where T : struct
    {
        public int Length { get { return 0; } }
    }
}

namespace Unity.Collections.LowLevel.Unsafe
{
    public static class NativeArrayUnsafeUtility
    {
        public static unsafe void* GetUnsafeReadOnlyPtr<T>(Unity.Collections.NativeArray<T> nativeArray) where T : struct { return null; }
    }
}

namespace UnityEngine.UI
{
    public class Selectable : Behaviour
    {
        public bool interactable { get; set; }
    }

    public class Button : Selectable
    {
        public sealed class ButtonClickedEvent : Events.UnityEvent { }
        public ButtonClickedEvent onClick { get { return null; } }
    }

    public class Slider : Selectable
    {
        public float value { get; set; }
    }

    public class Text : Behaviour
    {
        public string text { get; set; }
        public RectTransform rectTransform { get { return null; } }
    }

    public sealed class CanvasScaler : Behaviour { }

    public sealed class GraphicRaycaster : Behaviour { }

    public static class DefaultControls
    {
        public struct Resources { }
        public static GameObject CreateButton(Resources resources) { return null; }
        public static GameObject CreateSlider(Resources resources) { return null; }
        public static GameObject CreateText(Resources resources) { return null; }
    }
}

namespace UnityEngine.InputSystem
{
    public sealed class InputAction
    {
        public struct CallbackContext { }
        public event Action<CallbackContext> performed;
        public void Enable() { }
    }

    public class InputActionReference : Object
    {
        public InputAction action { get { return null; } }
    }
}

namespace UnityEngine.SceneManagement
{
    public struct Scene { }
}
