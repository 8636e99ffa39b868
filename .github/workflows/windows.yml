# The Windows plugin (vrparity.dll) for the lab's PC. Not run yet: the
# project's own machines are Linux only; scripts/build-windows.ps1 is the
# recipe (docs/cameras.md, "Windows").
name: windows
on: [push, workflow_dispatch]
jobs:
  plugin:
    runs-on: windows-2022
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - uses: ilammy/msvc-dev-cmd@v1
      - name: Tools
        run: choco install -y ninja llvm
      - name: Rust
        run: rustup toolchain install stable --profile minimal && rustup default stable
      - name: OpenCV cache
        uses: actions/cache@v4
        with:
          path: ~\AppData\Local\vrparity
          key: opencv-5.1.0.95-msvc-mt-${{ hashFiles('scripts/build-windows.ps1') }}
      - name: Build and test
        shell: pwsh
        run: scripts/build-windows.ps1 -Test
      - uses: actions/upload-artifact@v4
        with:
          name: vrparity-windows-x86_64
          path: unity/Plugins/Windows/x86_64/vrparity.dll
