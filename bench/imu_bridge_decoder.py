"""Decoder throughput on the reference layout (SCC4, 120-byte frames; --layout another), one core, as frames per second."""

import argparse
import pathlib
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src" / "autocal_core"))

from imu_bridge.decoder import FrameDecoder, encode_frames  # noqa: E402
from autocal_core.layout import load_layout  # noqa: E402


def measure(layout, data, read_size, repeat):
    """Best of repeat runs: frames/s decoding data in reads of read_size bytes."""
    chunks = [data[i:i + read_size] for i in range(0, len(data), read_size)]
    best, frames = 0.0, 0
    for _ in range(repeat):
        decoder = FrameDecoder(layout)
        start = time.process_time()
        frames = 0
        for chunk in chunks:
            frames += len(decoder.feed(chunk, 0.0))
        frames += len(decoder.idle())  # the line falls silent: the last frame's length is proven
        elapsed = time.process_time() - start
        best = max(best, frames / elapsed)
    return best, frames, decoder.stats


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--frames", type=int, default=200_000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--layout", default=str(ROOT / "src/autocal_core/layouts/scc4.yaml"),
                        help="layout file (e.g. scc4_crc.yaml: the cost of the frame checksum)")
    args = parser.parse_args()
    layout = load_layout(args.layout)
    rng = np.random.default_rng(0)
    values = rng.normal(scale=50, size=(args.frames, len(layout.fields))).astype(np.float32)
    data = encode_frames(layout, np.arange(args.frames), values)
    print(f"decoder, layout {layout.frame_id.decode()} ({layout.frame_length}-byte frames), "
          f"{args.frames} frames, best of {args.repeat}, CPU time of this process")
    for read_size in (layout.frame_length, 512, 4096, 65536):
        rate, frames, stats = measure(layout, data, read_size, args.repeat)
        assert frames == args.frames and stats.lost_frames == 0, stats
        print(f"  reads of {read_size:6d} bytes: {rate:12,.0f} frames/s")
    # A damaged stream: 1% of frames cut short and followed by garbage.
    damaged = []
    n = layout.frame_length
    for i in range(0, args.frames, 100):
        block = data[i * n:(i + 100) * n]
        damaged.append(block[:-60] + b"\x00junk\xff\xff\xff")
    rate, frames, stats = measure(layout, b"".join(damaged), 4096, args.repeat)
    print(f"  damaged stream, 4096-byte reads: {rate:12,.0f} frames/s ({stats.rejected_frames} rejected, "
          f"{stats.resyncs} resyncs, {stats.lost_frames} lost)")


if __name__ == "__main__":
    main()
