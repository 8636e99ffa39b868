#!/usr/bin/env bash
# Measures the Unity component's camera preview cost under mono
# (tests/csharp/measure/PreviewCost.cs); the figures are in
# unity/Documentation~/index.md ("The camera preview's cost").
set -euo pipefail
cd "$(dirname "$0")/.."
out=target/csharp-measure
mkdir -p "$out"
find unity/Runtime/Interop unity/Runtime/Api -name '*.cs' | sort | xargs mcs -langversion:7 -unsafe -optimize+ -target:library -out:"$out/VrParity.dll"
mcs -langversion:7 -optimize+ -out:"$out/PreviewCost.exe" -r:"$out/VrParity.dll" tests/csharp/measure/PreviewCost.cs
mono "$out/PreviewCost.exe"
