# Builds the Windows plugin, vrparity.dll, with the same OpenCV 5.1 as Linux:
# from the source in PyPI's opencv-contrib-python-headless sdist (sha256
# pinned), static, the static C runtime (/MT), only the modules vrparity uses,
# nothing downloaded during the build. The dll then needs only Windows' own
# DLLs (checked with dumpbin at the end).
#
# NOT RUN YET: the project's machines have no Windows; this is the recipe of
# the Linux build (scripts/build-opencv.sh, scripts/build-unity-plugin.sh)
# for a Windows runner with Visual Studio 2022 (C++), CMake, Ninja, Python 3,
# LLVM (libclang for the opencv crate) and Rust stable (x86_64-pc-windows-msvc).
# .github/workflows/windows.yml runs it.
#
#   powershell -ExecutionPolicy Bypass -File scripts\build-windows.ps1 [-Features realsense,uvc] [-Test]
# (-Test also runs the library's unit tests against the same OpenCV)
param([string]$Features = "", [switch]$Test)
$ErrorActionPreference = "Stop"
Set-Location (Join-Path $PSScriptRoot "..")

$version = "5.1.0.95"
$sdist = "opencv_contrib_python_headless-$version.tar.gz"
$sha256 = "5044818ec42c92175611f04c789927e6d99eab2d3fccbd413aae3f7747b5eb42"
$modules = "core,imgproc,flann,geometry,features,objdetect,imgcodecs,videoio"
$cache = if ($env:VRPARITY_CACHE) { $env:VRPARITY_CACHE } else { Join-Path $env:LOCALAPPDATA "vrparity" }
$prefix = Join-Path $cache "opencv-$version-msvc-mt"
New-Item -ItemType Directory -Force -Path $cache | Out-Null

if (-not (Test-Path (Join-Path $prefix ".complete"))) {
  $archive = Join-Path $cache $sdist
  if (-not (Test-Path $archive) -or (Get-FileHash $archive -Algorithm SHA256).Hash.ToLower() -ne $sha256) {
    $constraints = Join-Path $cache "constraints.txt"
    Set-Content -Path $constraints -Value "scikit-build==0.18.1"
    $env:PIP_CONSTRAINT = $constraints
    python -m pip download --no-deps --no-binary=opencv-contrib-python-headless "opencv-contrib-python-headless==$version" -d $cache
    if ((Get-FileHash $archive -Algorithm SHA256).Hash.ToLower() -ne $sha256) { throw "$sdist does not match its pinned sha256" }
  }
  $work = Join-Path $cache "build-$version-msvc-mt"
  if (Test-Path $work) { Remove-Item -Recurse -Force $work }
  New-Item -ItemType Directory -Force -Path $work | Out-Null
  tar -xzf $archive -C $work "opencv_contrib_python_headless-$version/opencv"
  $src = Join-Path $work "opencv_contrib_python_headless-$version/opencv"
  cmake -S $src -B (Join-Path $work "build") -G Ninja -DCMAKE_BUILD_TYPE=Release `
    -DCMAKE_INSTALL_PREFIX="$prefix" -DBUILD_SHARED_LIBS=OFF -DBUILD_WITH_STATIC_CRT=ON `
    -DBUILD_LIST="$modules" -DBUILD_ZLIB=ON -DWITH_JPEG=ON -DBUILD_JPEG=ON `
    -DWITH_IPP=OFF -DWITH_OPENCL=OFF -DWITH_TBB=OFF -DWITH_ADE=OFF -DWITH_ITT=OFF -DWITH_OPENMP=OFF `
    -DWITH_LAPACK=OFF -DWITH_EIGEN=OFF -DWITH_PROTOBUF=OFF -DWITH_FLATBUFFERS=OFF -DWITH_KLEIDICV=OFF `
    -DWITH_CAROTENE=OFF -DWITH_FASTCV=OFF -DWITH_CUDA=OFF -DWITH_VULKAN=OFF -DWITH_FFMPEG=OFF `
    -DWITH_GSTREAMER=OFF -DWITH_MSMF=ON -DWITH_DSHOW=ON -DWITH_OBSENSOR=OFF `
    -DWITH_PNG=OFF -DWITH_SPNG=OFF -DWITH_TIFF=OFF -DWITH_WEBP=OFF -DWITH_OPENJPEG=OFF -DWITH_JASPER=OFF `
    -DWITH_OPENEXR=OFF -DWITH_AVIF=OFF -DWITH_JPEGXL=OFF -DWITH_IMGCODEC_GIF=OFF `
    -DBUILD_TESTS=OFF -DBUILD_PERF_TESTS=OFF -DBUILD_EXAMPLES=OFF -DBUILD_DOCS=OFF -DBUILD_opencv_apps=OFF `
    -DBUILD_JAVA=OFF -DBUILD_opencv_python3=OFF -DBUILD_opencv_js=OFF
  if ($LASTEXITCODE -ne 0) { throw "OpenCV configure failed" }
  cmake --build (Join-Path $work "build") --parallel
  if ($LASTEXITCODE -ne 0) { throw "OpenCV build failed" }
  cmake --install (Join-Path $work "build")
  if ($LASTEXITCODE -ne 0) { throw "OpenCV install failed" }
  New-Item -ItemType File -Path (Join-Path $prefix ".complete") | Out-Null
}

# Every static library of the install, dependants first (the MSVC linker
# searches all libraries anyway); names as the opencv crate wants them.
$libs = Get-ChildItem -Recurse -Path $prefix -Filter *.lib | Where-Object { $_.FullName -match "staticlib" }
$order = "videoio","imgcodecs","objdetect","features","geometry","flann","imgproc","core"
$sorted = @()
foreach ($m in $order) { $sorted += $libs | Where-Object { $_.BaseName -match "^opencv_$m\d*$" } }
$sorted += $libs | Where-Object { $_.BaseName -notmatch "^opencv_" }
$env:OPENCV_INCLUDE_PATHS = (Join-Path $prefix "include")
$env:OPENCV_LINK_PATHS = (($libs | ForEach-Object { $_.DirectoryName }) | Sort-Object -Unique) -join ","
$env:OPENCV_LINK_LIBS = ($sorted | ForEach-Object { "static=" + $_.BaseName }) -join ","
$env:OPENCV_MSVC_CRT = "static"
$env:RUSTFLAGS = "-C target-feature=+crt-static"

# AprilTag 3's C sources (the detector's fallback, compiled in by build.rs):
# Debian's upstream tarball, as scripts/fetch-apriltag.sh fetches it on Linux.
$atVersion = "3.3.0"
$atSha256 = "68ef6640f55aac6566ba8d030a4e7d960446d5b9340dfb61e79b9f92a08b1032"
$atSrc = Join-Path $cache "apriltag-$atVersion"
if (-not (Test-Path (Join-Path $atSrc "apriltag_quad_thresh.c"))) {
  $atArchive = Join-Path $cache "apriltag_$atVersion.orig.tar.gz"
  Invoke-WebRequest -Uri "http://deb.debian.org/debian/pool/main/a/apriltag/apriltag_$atVersion.orig.tar.gz" -OutFile $atArchive
  if ((Get-FileHash -Algorithm SHA256 $atArchive).Hash.ToLower() -ne $atSha256) { throw "apriltag source: wrong sha256" }
  New-Item -ItemType Directory -Force -Path $atSrc | Out-Null
  tar -xzf $atArchive -C $atSrc --strip-components=1
  if ($LASTEXITCODE -ne 0) { throw "apriltag source: unpack failed" }
}
$env:VRPARITY_APRILTAG_SRC = $atSrc

$cargoArgs = @("build", "--release", "--lib")
if ($Features) { $cargoArgs += @("--features", $Features) }
cargo @cargoArgs
if ($LASTEXITCODE -ne 0) { throw "cargo build failed" }
$dll = "target/release/vrparity.dll"
$dest = "unity/Plugins/Windows/x86_64"
New-Item -ItemType Directory -Force -Path $dest | Out-Null
Copy-Item $dll $dest

# One file: nothing but Windows' own DLLs (and realsense2.dll with the feature).
$deps = (dumpbin /dependents $dll | Select-String "^\s+\S+\.dll$").Line.Trim()
$allowed = "^(KERNEL32|USER32|ADVAPI32|WS2_32|bcrypt|ntdll|ole32|OLEAUT32|mfplat|mf|mfreadwrite|MFPlat|api-ms-win-.*|realsense2)\.dll$"
$bad = $deps | Where-Object { $_ -notmatch $allowed }
Write-Host "vrparity.dll needs: $($deps -join ', ')"
if ($bad) { throw "vrparity.dll needs more than Windows' own DLLs: $($bad -join ', ')" }
if ($Test) {
  cargo test --release --lib
  if ($LASTEXITCODE -ne 0) { throw "cargo test failed" }
}
