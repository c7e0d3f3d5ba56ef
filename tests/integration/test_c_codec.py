"""The C codec, compiled with the system `cc`: golden vectors, drift against Python, fuzz corpus.

Every golden vector is decoded by the C decoder and printed field by field; OK frames must also
re-encode to the same bytes. A corpus of 100k random and mutated frames is decoded by C (built with
ASan/UBSan where they run) and by Python, and both must give the same verdict for every frame.
Each is built for this machine and again as 32-bit code (-m32), as the ESP32 will build it.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import random
import subprocess

import pytest

from firmware_protocol import gen_vectors, schema
from firmware_protocol.codec import DEVICE_MAX_PEERS, Codec, DecodeError
from firmware_protocol.messages import MESSAGES, Reject
from firmware_protocol.timing import TIMING
from tests.integration import c_harness

VECTORS = json.loads(gen_vectors.VECTORS_PATH.read_text())
KEY_HEX = VECTORS["test_key_hex"]
CORPUS_FRAMES = 100_000


def _arch(name: str) -> tuple[str, ...]:
    """The target flags of a build: the machine's own, or 32-bit as the ESP32 is."""
    if name == "native":
        return ()
    if not c_harness.builds_and_runs(*c_harness.M32):
        pytest.skip("cc cannot build 32-bit programs here (apt-get install gcc-multilib)")
    return c_harness.M32


@pytest.fixture(scope="module", params=["native", "m32"])
def harness(request, tmp_path_factory):
    arch = _arch(request.param)
    out = tmp_path_factory.mktemp(f"c_codec_{request.param}")
    return c_harness.compile_program(
        c_harness.harness_source(), out, "harness", sanitize=True, arch=arch
    )


def _run_text(harness, tmp_path, lines: list[str]) -> list[str]:
    script = tmp_path / "input.txt"
    script.write_text("\n".join(lines) + "\n")
    result = subprocess.run(
        [str(harness), "text", KEY_HEX, str(script)], capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 0, result.stderr
    return result.stdout.splitlines()


def test_c_decoder_matches_every_golden_vector(harness, tmp_path):
    lines, expected = [], []
    for vector in VECTORS["vectors"]:
        bound = vector.get("receiver_bound", True)
        boot = VECTORS["receiver_boot_id"] if bound else "-"
        lines.append(f"V {int(vector['receiver_has_key'])} {boot}")
        for frame in vector["frames"]:
            lines.append(f"F {frame['hex']}")
            expected.append(f"{vector['name']}: {c_harness.format_expected(frame)}")
    names = [f"{v['name']}: " for v in VECTORS["vectors"] for _ in v["frames"]]
    got = [
        name + line for name, line in zip(names, _run_text(harness, tmp_path, lines), strict=True)
    ]
    assert got == expected


def test_c_sha256_and_hmac_match_hashlib(harness, tmp_path):
    rng = random.Random(3)
    cases = [rng.randbytes(n) for n in (0, 1, 55, 56, 63, 64, 65, 119, 128, 1000)]
    keys = [rng.randbytes(n) for n in (1, 32, 64, 65, 100)]
    lines = [f"S {data.hex()}" for data in cases]
    lines += [f"H {key.hex()} {data.hex()}" for key in keys for data in cases[:4]]
    expected = [hashlib.sha256(data).hexdigest() for data in cases]
    expected += [hmac.new(k, d, "sha256").hexdigest() for k in keys for d in cases[:4]]
    assert _run_text(harness, tmp_path, lines) == expected


def test_c_header_constants_match_python(tmp_path):
    exe = c_harness.compile_program(c_harness.info_source(), tmp_path, "info", sanitize=False)
    out = subprocess.run([str(exe)], capture_output=True, text=True, timeout=30).stdout.split("\n")
    expected = [
        f"seed {schema.CRC_SEED}",
        f"hash {schema.SCHEMA_HASH.hex()}",
        f"version {schema.PROTOCOL_VERSION}",
        f"max_frame {schema.MAX_FRAME_BYTES}",
        f"reject_count {len(Reject)}",
        f"max_peers {DEVICE_MAX_PEERS}",
    ]
    expected += [f"timing {name} {value}" for name, value in TIMING.items()]
    expected += [f"message {s.name} {s.msg_id} {s.size} 1" for s in MESSAGES.values()]
    assert out[:-1] == expected


def _python_verdicts(corpus: list[bytes]) -> bytes:
    receiver, peers = VECTORS["receiver_id"], VECTORS["receiver_max_peers"]
    keyed = Codec(
        receiver, bytes.fromhex(KEY_HEX), max_peers=peers, boot_id=VECTORS["receiver_boot_id"]
    )
    open_ = Codec(receiver, max_peers=peers)
    verdicts = bytearray()
    for frame in corpus:
        for codec in (keyed, open_):
            try:
                codec.decode(frame)
                verdicts.append(0)
            except DecodeError as exc:
                verdicts.append(exc.reason.value)
    return bytes(verdicts)


def test_c_decoder_survives_and_agrees_with_python_on_a_fuzz_corpus(harness, tmp_path):
    corpus = c_harness.fuzz_corpus(CORPUS_FRAMES, seed=20261213)
    corpus_path, verdict_path = tmp_path / "corpus.bin", tmp_path / "verdicts.bin"
    c_harness.write_corpus(corpus, corpus_path)
    result = subprocess.run(
        [str(harness), "corpus", KEY_HEX, str(corpus_path), str(verdict_path)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, f"C harness exit {result.returncode}: {result.stderr[-2000:]}"
    c_verdicts = verdict_path.read_bytes()
    py_verdicts = _python_verdicts(corpus)
    assert len(c_verdicts) == 2 * len(corpus)
    for index, (c, py) in enumerate(zip(c_verdicts, py_verdicts, strict=True)):
        assert c == py, (
            f"frame {index // 2} ({'keyed' if index % 2 == 0 else 'no key'} decoder): C says "
            f"{c}, Python says {py}; frame {corpus[index // 2].hex()}"
        )
    seen = set(py_verdicts)
    print(f"\nfuzz corpus: {len(corpus)} frames, verdicts seen: {sorted(seen)}, "
          f"sanitizers: {c_harness.sanitizers_work()}")  # fmt: skip
    assert 0 in seen and len(seen) >= 10  # the corpus reaches deep checks, not only the magic
    assert {Reject.REFLECTED.value, Reject.TOO_MANY_SENDERS.value} <= seen  # the sender checks


@pytest.mark.parametrize("target", ["native", "m32"])
def test_the_firmware_example_in_firmware_md_builds_and_follows_the_rules(tmp_path, target):
    example = tmp_path / "device_example.c"
    example.write_text(c_harness.firmware_example())
    exe = c_harness.compile_program(
        c_harness.SCENARIO, tmp_path, "scenario", sanitize=True, extra=(example,),
        arch=_arch(target),
    )  # fmt: skip
    result = subprocess.run([str(exe)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines() == c_harness.SCENARIO_EXPECTED
