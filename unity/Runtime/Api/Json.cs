using System;
using System.Collections.Generic;
using System.Globalization;
using System.Text;

namespace VrParity
{
    /// <summary>
    /// A small JSON reader and writer for the session and calibration files, so
    /// the plain API needs neither UnityEngine.JsonUtility nor a package.
    /// Objects are Dictionary&lt;string, object&gt;, arrays List&lt;object&gt;,
    /// numbers double, plus string, bool and null.
    /// </summary>
    public static class Json
    {
        public static object Parse(string text)
        {
            int i = 0;
            object v = Value(text, ref i);
            Skip(text, ref i);
            if (i != text.Length)
            {
                throw Error(text, i, "unexpected text after the value");
            }
            return v;
        }

        private static FormatException Error(string text, int i, string what)
        {
            int line = 1;
            for (int k = 0; k < i && k < text.Length; k++)
            {
                if (text[k] == '\n')
                {
                    line++;
                }
            }
            return new FormatException("JSON line " + line + ": " + what);
        }

        private static void Skip(string s, ref int i)
        {
            while (i < s.Length && char.IsWhiteSpace(s[i]))
            {
                i++;
            }
        }

        private static object Value(string s, ref int i)
        {
            Skip(s, ref i);
            if (i >= s.Length)
            {
                throw Error(s, i, "unexpected end");
            }
            char c = s[i];
            if (c == '{')
            {
                var o = new Dictionary<string, object>();
                i++;
                Skip(s, ref i);
                if (i < s.Length && s[i] == '}')
                {
                    i++;
                    return o;
                }
                while (true)
                {
                    Skip(s, ref i);
                    if (i >= s.Length || s[i] != '"')
                    {
                        throw Error(s, i, "expected a key");
                    }
                    string key = String(s, ref i);
                    Skip(s, ref i);
                    if (i >= s.Length || s[i] != ':')
                    {
                        throw Error(s, i, "expected ':'");
                    }
                    i++;
                    o[key] = Value(s, ref i);
                    Skip(s, ref i);
                    if (i < s.Length && s[i] == ',')
                    {
                        i++;
                        continue;
                    }
                    if (i < s.Length && s[i] == '}')
                    {
                        i++;
                        return o;
                    }
                    throw Error(s, i, "expected ',' or '}'");
                }
            }
            if (c == '[')
            {
                var a = new List<object>();
                i++;
                Skip(s, ref i);
                if (i < s.Length && s[i] == ']')
                {
                    i++;
                    return a;
                }
                while (true)
                {
                    a.Add(Value(s, ref i));
                    Skip(s, ref i);
                    if (i < s.Length && s[i] == ',')
                    {
                        i++;
                        continue;
                    }
                    if (i < s.Length && s[i] == ']')
                    {
                        i++;
                        return a;
                    }
                    throw Error(s, i, "expected ',' or ']'");
                }
            }
            if (c == '"')
            {
                return String(s, ref i);
            }
            if (Word(s, ref i, "true")) return true;
            if (Word(s, ref i, "false")) return false;
            if (Word(s, ref i, "null")) return null;
            int start = i;
            while (i < s.Length && "+-0123456789.eE".IndexOf(s[i]) >= 0)
            {
                i++;
            }
            double d;
            if (i == start || !double.TryParse(s.Substring(start, i - start), NumberStyles.Float, CultureInfo.InvariantCulture, out d))
            {
                throw Error(s, start, "expected a value");
            }
            return d;
        }

        private static bool Word(string s, ref int i, string word)
        {
            if (string.CompareOrdinal(s, i, word, 0, word.Length) == 0)
            {
                i += word.Length;
                return true;
            }
            return false;
        }

        private static string String(string s, ref int i)
        {
            var sb = new StringBuilder();
            i++;
            while (i < s.Length)
            {
                char c = s[i++];
                if (c == '"')
                {
                    return sb.ToString();
                }
                if (c != '\\')
                {
                    sb.Append(c);
                    continue;
                }
                if (i >= s.Length)
                {
                    break;
                }
                char e = s[i++];
                switch (e)
                {
                    case 'n': sb.Append('\n'); break;
                    case 't': sb.Append('\t'); break;
                    case 'r': sb.Append('\r'); break;
                    case 'b': sb.Append('\b'); break;
                    case 'f': sb.Append('\f'); break;
                    case 'u':
                        if (i + 4 > s.Length)
                        {
                            throw Error(s, i, "bad \\u escape");
                        }
                        sb.Append((char)int.Parse(s.Substring(i, 4), NumberStyles.HexNumber, CultureInfo.InvariantCulture));
                        i += 4;
                        break;
                    default: sb.Append(e); break;
                }
            }
            throw Error(s, i, "unterminated string");
        }

        /// <summary>Appends <paramref name="value"/> as a JSON string literal.</summary>
        public static void WriteString(StringBuilder sb, string value)
        {
            sb.Append('"');
            foreach (char c in value)
            {
                switch (c)
                {
                    case '"': sb.Append("\\\""); break;
                    case '\\': sb.Append("\\\\"); break;
                    case '\n': sb.Append("\\n"); break;
                    case '\r': sb.Append("\\r"); break;
                    case '\t': sb.Append("\\t"); break;
                    default:
                        if (c < ' ')
                        {
                            sb.AppendFormat(CultureInfo.InvariantCulture, "\\u{0:x4}", (int)c);
                        }
                        else
                        {
                            sb.Append(c);
                        }
                        break;
                }
            }
            sb.Append('"');
        }

        /// <summary>A number in the shortest form that reads back to the same double.</summary>
        public static string Number(double v)
        {
            if (double.IsNaN(v) || double.IsInfinity(v))
            {
                throw new ArgumentException("JSON cannot hold " + v);
            }
            return v.ToString("R", CultureInfo.InvariantCulture);
        }

        // Typed access with errors that name the key.

        public static Dictionary<string, object> Object(object v, string what)
        {
            var o = v as Dictionary<string, object>;
            if (o == null)
            {
                throw new FormatException(what + " must be an object");
            }
            return o;
        }

        public static object Get(Dictionary<string, object> o, string key, string what)
        {
            object v;
            if (!o.TryGetValue(key, out v))
            {
                throw new FormatException(what + " has no \"" + key + "\"");
            }
            return v;
        }

        public static double GetNumber(Dictionary<string, object> o, string key, string what)
        {
            object v = Get(o, key, what);
            if (!(v is double))
            {
                throw new FormatException(what + "." + key + " must be a number");
            }
            return (double)v;
        }

        public static string GetString(Dictionary<string, object> o, string key, string what)
        {
            var v = Get(o, key, what) as string;
            if (v == null)
            {
                throw new FormatException(what + "." + key + " must be a string");
            }
            return v;
        }

        public static double[] GetNumbers(Dictionary<string, object> o, string key, int count, string what)
        {
            var a = Get(o, key, what) as List<object>;
            if (a == null || a.Count != count)
            {
                throw new FormatException(what + "." + key + " must be an array of " + count + " numbers");
            }
            var r = new double[count];
            for (int k = 0; k < count; k++)
            {
                if (!(a[k] is double))
                {
                    throw new FormatException(what + "." + key + "[" + k + "] must be a number");
                }
                r[k] = (double)a[k];
            }
            return r;
        }
    }
}
