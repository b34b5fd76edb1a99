"""Extract real shaker recordings from a SoundFont 2 file into tests/data/real_shakers/ with a
manifest (issue #36: real recordings to learn from and to test on; nothing is downloaded at
run time).

A SoundFont's ``sdta/smpl`` chunk holds 16-bit PCM; ``pdta/shdr`` names each sample with its
start, end and rate. Each wanted sample is written as a mono 16-bit WAV, unchanged, and the
manifest names its package, version, path inside the package, sample name, licence, SHA-256 and
split ("train", or "held_out": never tuned on).

    apt-get download fluid-soundfont-gm && dpkg-deb -x fluid-soundfont-gm_3.1-5.3_all.deb x
    .venv/bin/python scripts/experiments/real_shakers/extract.py \\
        x/usr/share/sounds/sf2/FluidR3_GM.sf2 --out tests/data/real_shakers --overwrite
"""

from __future__ import annotations

import argparse
import hashlib
import json
import struct
from pathlib import Path

import numpy as np

SOURCE = {"package": "fluid-soundfont-gm (Debian)", "version": "3.1-5.3",
          "path": "/usr/share/sounds/sf2/FluidR3_GM.sf2",
          "licence": "MIT (Copyright 2000-2002, 2008 Frank Wen; see LICENSE-FluidR3.txt)"}
# sample name in the SoundFont -> (file, split); the right channels are the held-out takes
WANTED = {
    "Maracas(L)": ("fluidr3_maracas_l.wav", "train"),
    "Maracas(R)": ("fluidr3_maracas_r.wav", "held_out"),
    "Small Shaker (L)": ("fluidr3_small_shaker_l.wav", "train"),
    "Small Shaker (R)": ("fluidr3_small_shaker_r.wav", "held_out"),
    "Cabasa(L)": ("fluidr3_cabasa_l.wav", "train"),
    "Cabasa(R)": ("fluidr3_cabasa_r.wav", "held_out"),
}


def _chunks(data: bytes, start: int, stop: int):
    """(id, payload offset, size) of the RIFF chunks in ``data[start:stop]``."""
    offset = start
    while offset + 8 <= stop:
        cid, size = data[offset:offset + 4], struct.unpack("<I", data[offset + 4:offset + 8])[0]
        yield cid, offset + 8, size
        offset += 8 + size + (size & 1)


def read_samples(path: Path) -> tuple[np.ndarray, dict[str, tuple[int, int, int]]]:
    """(all 16-bit PCM of the file, {sample name: (start, end, rate)})."""
    data = path.read_bytes()
    if data[:4] != b"RIFF" or data[8:12] != b"sfbk":
        raise SystemExit(f"{path}: not a SoundFont 2 file (no RIFF sfbk header)")
    pcm, headers = None, {}
    for cid, offset, size in _chunks(data, 12, len(data)):
        if cid != b"LIST":
            continue
        kind = data[offset:offset + 4]
        for sub, o, s in _chunks(data, offset + 4, offset + size):
            if kind == b"sdta" and sub == b"smpl":
                pcm = np.frombuffer(data[o:o + s], dtype="<i2")
            elif kind == b"pdta" and sub == b"shdr":
                for k in range(s // 46):
                    record = data[o + 46 * k:o + 46 * (k + 1)]
                    name = record[:20].split(b"\0")[0].decode("latin-1")
                    start, end, _, _, rate = struct.unpack("<5I", record[20:40])
                    headers[name] = (start, end, rate)
    if pcm is None or not headers:
        raise SystemExit(f"{path}: no sample data (sdta/smpl) or sample headers (pdta/shdr)")
    return pcm, headers


def main(argv: list[str] | None = None) -> None:
    import soundfile

    from percussion_gym.fileio import atomic_files

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("soundfont", type=Path)
    parser.add_argument("--out", type=Path, default=Path("tests/data/real_shakers"))
    parser.add_argument("--overwrite", action="store_true", help="replace a manifest that exists")
    args = parser.parse_args(argv)
    manifest_path = args.out / "manifest.json"
    if manifest_path.exists() and not args.overwrite:
        raise SystemExit(f"{manifest_path} exists: pass --overwrite to replace it")
    pcm, headers = read_samples(args.soundfont)
    missing = [name for name in WANTED if name not in headers]
    if missing:
        raise SystemExit(f"{args.soundfont}: no sample named {', '.join(missing)}")
    args.out.mkdir(parents=True, exist_ok=True)
    entries = []
    with atomic_files(args.out) as stage:
        for name, (filename, split) in WANTED.items():
            start, end, rate = headers[name]
            samples = pcm[start:end]
            target = stage(filename)
            soundfile.write(str(target), samples, rate, subtype="PCM_16", format="WAV")
            entries.append({"file": filename, "sample": name, "split": split, "rate_hz": rate,
                            "n_samples": int(samples.size), "duration_s": samples.size / rate,
                            "sha256": hashlib.sha256(target.read_bytes()).hexdigest(), **SOURCE})
        stage(manifest_path.name).write_text(json.dumps({"recordings": entries}, indent=2) + "\n")
    print(f"{len(entries)} recordings and {manifest_path} written")


if __name__ == "__main__":
    main()
