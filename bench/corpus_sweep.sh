#!/usr/bin/env bash
# Issue 27's format sweep: every medical image file (DICOM, NIfTI, NRRD, MetaImage, MINC) of the
# public test corpora other imaging libraries ship, through SimpleITK and through medxr (convert to
# NRRD, read back), compared file by file. The corpora and SimpleITK are installed outside the
# repository: a venv with pydicom (its wheel's data/test_files), pydicom-data and nibabel
# (tests/data), and Debian's insighttoolkit5-examples (apt, when it is not installed).
# Usage: bench/corpus_sweep.sh
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${MEDXR_CORPUS_VENV:-$HOME/.cache/medxr/corpus-venv}"
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install -q "SimpleITK==2.5.*" pydicom pydicom-data nibabel numpy
fi
itk=/usr/share/doc/insighttoolkit5-examples/examples/Data
if [ ! -d "$itk" ]; then
    sudo_or_not=$([ "$(id -u)" = 0 ] && echo "" || echo sudo)
    DEBIAN_FRONTEND=noninteractive $sudo_or_not apt-get install -y -q insighttoolkit5-examples >&2
fi
cargo build --locked --bin medxr >&2
medxr="$(realpath "${CARGO_TARGET_DIR:-target}")/debug/medxr"
site=$("$venv/bin/python" -c "import pydicom, os; print(os.path.dirname(os.path.dirname(pydicom.__file__)))")
"$venv/bin/python" bench/corpus_sweep.py "$medxr" \
    "pydicom=$site/pydicom/data/test_files" \
    "pydicom-data=$site/data_store/data" \
    "nibabel=$site/nibabel/tests/data" \
    "itk-examples=$itk"
