"""The Nano's plain-C frame encoder, compiled with the host gcc, produces the Python codec's golden bytes."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from hal.sensorboard import codec

FIRMWARE = Path(codec.__file__).parent / "firmware"

HARNESS = r"""
#include <stdio.h>
#include <stdlib.h>
#include "frame.h"

/* argv: seq ir0..ir6 steel roll status ; prints the frame as hex */
int main(int argc, char **argv) {
    if (argc != 12) return 2;
    avis_frame_t f;
    f.seq = (uint16_t)strtol(argv[1], 0, 10);
    for (int i = 0; i < AVIS_N_IR; i++) f.ir_mm[i] = (uint16_t)strtol(argv[2 + i], 0, 10);
    f.steel = (uint8_t)strtol(argv[9], 0, 10);
    f.roll_mrad = (int16_t)strtol(argv[10], 0, 10);
    f.status = (uint8_t)strtol(argv[11], 0, 10);
    uint8_t out[AVIS_FRAME_LEN];
    if (avis_encode_frame(&f, out) != AVIS_FRAME_LEN) return 3;
    for (int i = 0; i < AVIS_FRAME_LEN; i++) printf("%02x", out[i]);
    printf("\n");
    const char *check = "123456789";
    printf("%04x\n", avis_crc16_ccitt((const uint8_t *)check, 9));
    return 0;
}
"""


@pytest.fixture(scope="module")
def encoder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    gcc = shutil.which("gcc") or shutil.which("cc")
    if gcc is None:
        pytest.skip("no host C compiler")
    d = tmp_path_factory.mktemp("fw")
    (d / "main.c").write_text(HARNESS)
    exe = d / "encode"
    subprocess.run(
        [gcc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-I", str(FIRMWARE),
         str(FIRMWARE / "frame.c"), str(d / "main.c"), "-o", str(exe)],
        check=True, capture_output=True, text=True,
    )  # fmt: skip
    return exe


def run_encoder(exe: Path, frame: codec.RawFrame) -> list[str]:
    steel = int(frame.steel[0]) | (int(frame.steel[1]) << 1)
    args = [frame.seq, *frame.ir_mm, steel, frame.roll_mrad, frame.status]
    out = subprocess.run([str(exe), *map(str, args)], check=True, capture_output=True, text=True)
    return out.stdout.split()


@pytest.mark.parametrize("index", range(len(codec.golden_frames())))
def test_c_encoder_matches_the_python_golden_vector(encoder, index):
    frame, golden_hex = codec.golden_frames()[index]
    assert run_encoder(encoder, frame)[0] == golden_hex


def test_c_crc_matches_the_check_value(encoder):
    frame, _ = codec.golden_frames()[0]
    assert run_encoder(encoder, frame)[1] == "29b1"


def test_sketch_includes_the_c_encoder():
    sketch = (FIRMWARE / "avis_sensorboard.ino").read_text()
    assert '#include "frame.h"' in sketch and "avis_encode_frame" in sketch
