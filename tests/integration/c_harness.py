"""Build the C codec with a test harness (system `cc`) and the inputs the harness reads.

The harness source is written here; its message printer is generated from the Python message
specs by name only, so it checks the C structs independently of `gen_c`'s layout code.
"""

from __future__ import annotations

import functools
import random
import shutil
import subprocess
from pathlib import Path

from firmware_protocol import schema
from firmware_protocol.gen_c import C_DIR, c_name
from firmware_protocol.gen_vectors import (
    OTHER_KEY,
    RECEIVER_ID,
    TEST_BOOT_ID,
    TEST_KEY,
    raw_frame,
)
from firmware_protocol.messages import MESSAGES
from firmware_protocol.session import session_key
from firmware_protocol.timing import TIMING

SESSION_KEY = session_key(TEST_KEY, TEST_BOOT_ID)
WARNINGS = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-O1"]
SANITIZE = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-g"]

HARNESS = r"""
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "rgblimp_protocol.h"

static int hexval(int c)
{
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    return -1;
}

static long parse_hex(const char *s, uint8_t *out, size_t cap)
{
    size_t n = 0;
    while (s[0] && s[0] != '\n' && s[0] != ' ') {
        int hi = hexval(s[0]), lo = hexval(s[1]);
        if (hi < 0 || lo < 0 || n >= cap) return -1;
        out[n++] = (uint8_t)(hi * 16 + lo);
        s += 2;
    }
    return (long)n;
}

static void print_hex(const uint8_t *p, size_t n)
{
    size_t i;
    for (i = 0; i < n; i++) printf("%02x", p[i]);
}

PRINT_MESSAGE

/* Lines: "V <0|1> <boot id|->" = a fresh decoder (with the key if 1, bound to that boot's
   session unless -); "F <hex>" = decode one frame; "H <hex key> <hex data>" = HMAC-SHA256;
   "S <hex data>" = SHA-256. */
static int run_text(const uint8_t *key, FILE *in)
{
    static char line[70000];
    static uint8_t data[33000], data2[33000];
    rgb_codec_t codec;
    int bound = 0;
    unsigned long boot = 0;
    rgb_codec_init(&codec, RECEIVER_ID, NULL);
    while (fgets(line, sizeof line, in)) {
        if (line[0] == 'V') {
            rgb_codec_init(&codec, RECEIVER_ID, line[2] == '1' ? key : NULL);
            bound = line[4] != '-';
            boot = bound ? strtoul(line + 4, NULL, 10) : 0;
            if (bound)
                rgb_codec_bind(&codec, (uint32_t)boot);
        } else if (line[0] == 'F') {
            rgb_header_t h;
            rgb_message_t m;
            long n = parse_hex(line + 2, data, sizeof data);
            int status;
            if (n < 0) return 3;
            status = rgb_decode(&codec, data, (size_t)n, &h, &m);
            if (status != RGB_OK) {
                printf("%s\n", rgb_reject_name(status));
                continue;
            }
            printf("OK %s version=%u msg_id=%u flags=%u sender_id=%u payload_len=%u sequence=%lu"
                   " timestamp_us=%llu |", rgb_message_name(h.msg_id), h.version, h.msg_id,
                   h.flags, h.sender_id, h.payload_len, (unsigned long)h.sequence,
                   (unsigned long long)h.timestamp_us);
            print_message(&m);
            {
                rgb_codec_t enc;
                size_t len2 = 0;
                rgb_codec_init(&enc, h.sender_id, (h.flags & RGB_FLAG_SIGNED) ? key : NULL);
                if (bound)
                    rgb_codec_bind(&enc, (uint32_t)boot);
                status = rgb_encode_frame(&enc, &m, h.sequence, h.timestamp_us, data2,
                                          sizeof data2, &len2);
                printf(" | reencode=%s\n", status == RGB_OK && len2 == (size_t)n
                       && memcmp(data, data2, len2) == 0 ? "same" : "differs");
            }
        } else if (line[0] == 'H') {
            uint8_t mac[32];
            char *space = strchr(line + 2, ' ');
            long kn = parse_hex(line + 2, data, sizeof data);
            long dn = space ? parse_hex(space + 1, data2, sizeof data2) : -1;
            if (kn < 0 || dn < 0) return 3;
            rgb_hmac_sha256(data, (size_t)kn, data2, (size_t)dn, mac);
            print_hex(mac, 32);
            printf("\n");
        } else if (line[0] == 'S') {
            rgb_sha256_t s;
            uint8_t digest[32];
            long dn = parse_hex(line + 2, data, sizeof data);
            if (dn < 0) return 3;
            rgb_sha256_init(&s);
            rgb_sha256_update(&s, data, (size_t)dn);
            rgb_sha256_final(&s, digest);
            print_hex(digest, 32);
            printf("\n");
        }
    }
    return 0;
}

/* Corpus: records of u16 length (little-endian) + bytes. Each record goes through a decoder
   with the key and one without; writes two status bytes per record to out. An OK frame must
   re-encode to the same bytes, else exit 4. */
static int run_corpus(const uint8_t *key, FILE *in, FILE *out)
{
    static uint8_t data[70000], again[RGB_MAX_FRAME_BYTES];
    rgb_codec_t keyed, open;
    int lo, hi, pass;
    rgb_codec_init(&keyed, RECEIVER_ID, key);
    rgb_codec_bind(&keyed, RECEIVER_BOOT_ID);
    rgb_codec_init(&open, RECEIVER_ID, NULL);
    while ((lo = fgetc(in)) != EOF && (hi = fgetc(in)) != EOF) {
        size_t n = (size_t)lo | ((size_t)hi << 8);
        /* decode from an exact-size heap copy so ASan sees any read past the frame */
        uint8_t *frame = malloc(n ? n : 1);
        if (frame == NULL || fread(data, 1, n, in) != n) return 3;
        memcpy(frame, data, n);
        for (pass = 0; pass < 2; pass++) {
            rgb_header_t h;
            rgb_message_t m;
            rgb_codec_t *c = pass == 0 ? &keyed : &open;
            int status = rgb_decode(c, frame, n, &h, &m);
            fputc(status, out);
            if (status == RGB_OK) {
                rgb_codec_t enc;
                size_t len2 = 0;
                rgb_codec_init(&enc, h.sender_id, (h.flags & RGB_FLAG_SIGNED) ? key : NULL);
                rgb_codec_bind(&enc, RECEIVER_BOOT_ID);
                if (rgb_encode_frame(&enc, &m, h.sequence, h.timestamp_us, again, sizeof again,
                                     &len2) != RGB_OK || len2 != n || memcmp(again, frame, n))
                    return 4;
            }
        }
        free(frame);
    }
    return 0;
}

int main(int argc, char **argv)
{
    uint8_t key[RGB_KEY_BYTES];
    FILE *in;
    int rc;
    if (argc < 4 || parse_hex(argv[2], key, sizeof key) != RGB_KEY_BYTES) return 2;
    in = fopen(argv[3], "rb");
    if (in == NULL) return 2;
    if (strcmp(argv[1], "text") == 0) {
        rc = run_text(key, in);
    } else {
        FILE *out = fopen(argv[4], "wb");
        if (out == NULL) return 2;
        rc = run_corpus(key, in, out);
        fclose(out);
    }
    fclose(in);
    return rc;
}
"""

INFO = r"""
#include <stdio.h>
#include "rgblimp_protocol.h"
int main(void)
{
    printf("seed %lu\n", (unsigned long)RGB_SCHEMA_CRC_SEED);
    printf("hash %s\n", RGB_SCHEMA_HASH_HEX);
    printf("version %d\n", RGB_PROTOCOL_VERSION);
    printf("max_frame %d\n", RGB_MAX_FRAME_BYTES);
    printf("reject_count %d\n", RGB_REJECT_COUNT);
    printf("max_peers %d\n", RGB_MAX_PEERS);
MESSAGE_LINES    return 0;
}
"""


def print_message_source() -> str:
    lines = ["static void print_message(const rgb_message_t *m)", "{", "    switch (m->msg_id) {"]
    for spec in MESSAGES.values():
        lines.append(f"    case {spec.msg_id}:")
        for f in spec.fields:
            member = f"m->body.{c_name(spec)}.{f.name}"
            if f.count != 1:
                lines.append(f'        printf(" {f.name}=[");')
                for i in range(f.count):
                    sep = "," if i else ""
                    lines.append(f'        printf("{sep}%lu", (unsigned long){member}[{i}]);')
                lines.append('        printf("]");')
            elif f.code == "f":
                lines.append(f'        printf(" {f.name}=%.9g", (double){member});')
            else:
                lines.append(f'        printf(" {f.name}=%llu", (unsigned long long){member});')
        lines.append("        break;")
    lines += ["    }", "}"]
    return "\n".join(lines)


def info_source() -> str:
    lines = [f'    printf("timing {name} %d\\n", (int)RGB_{name});' for name in TIMING]
    for spec in MESSAGES.values():
        macro = f"RGB_MSG_{c_name(spec).upper()}"
        struct_size = f"sizeof(rgb_{c_name(spec)}_t)" if spec.fields else "0"
        lines.append(
            f'    printf("message {spec.name} %d %d %d\\n", (int){macro}, (int){macro}_SIZE, '
            f"(int){struct_size} >= {spec.size});"
        )
    return INFO.replace("MESSAGE_LINES", "\n".join(lines) + "\n")


def format_expected(frame: dict) -> str:
    """What the harness prints for one golden-vector frame."""
    if frame["expect"] != "OK":
        return frame["expect"]
    h = frame["header"]
    head = " ".join(
        f"{k}={h[k]}"
        for k in ("version", "msg_id", "flags", "sender_id", "payload_len", "sequence")
    )
    parts = [f"OK {frame['message']} {head} timestamp_us={h['timestamp_us']} |"]
    for name, value in frame["fields"].items():
        if isinstance(value, list):
            parts.append(f" {name}=[" + ",".join(str(v) for v in value) + "]")
        elif isinstance(value, float):
            parts.append(f" {name}={value:.9g}")
        else:
            parts.append(f" {name}={value}")
    return "".join(parts) + " | reencode=same"


@functools.cache
def builds_and_runs(*flags: str) -> bool:
    """Whether cc can build and run a program with these flags here (ASan/UBSan are not in
    every container; -m32 needs Debian's gcc-multilib)."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "t.c"
        src.write_text("#include <stdio.h>\nint main(void) { return 0; }\n")
        exe = Path(tmp) / "t"
        try:
            subprocess.run(["cc", *flags, str(src), "-o", str(exe)], check=True,
                           capture_output=True, timeout=60)  # fmt: skip
            return subprocess.run([str(exe)], capture_output=True, timeout=30).returncode == 0
        except (subprocess.SubprocessError, OSError):
            return False


def sanitizers_work(arch: tuple[str, ...] = ()) -> bool:
    return builds_and_runs(*arch, *SANITIZE)


M32 = ("-m32",)
"""The ESP32 is a 32-bit target: the codec is also built and tested as 32-bit code."""


def compile_program(
    source: str,
    out_dir: Path,
    name: str,
    *,
    sanitize: bool,
    extra: tuple[Path, ...] = (),
    arch: tuple[str, ...] = (),
) -> Path:
    """Build `source` with the C codec (and `extra` sources) into out_dir/name; `arch` adds
    target flags (M32)."""
    if shutil.which("cc") is None:
        raise RuntimeError("no system C compiler `cc` on PATH")
    src = out_dir / f"{name}.c"
    src.write_text(source)
    exe = out_dir / name
    flags = [*arch, *WARNINGS] + (SANITIZE if sanitize and sanitizers_work(arch) else [])
    sources = [str(src), *map(str, extra), str(C_DIR / "rgblimp_protocol.c")]
    cmd = ["cc", *flags, "-I", str(C_DIR), *sources, "-o"]
    result = subprocess.run([*cmd, str(exe)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, f"cc failed:\n{' '.join(cmd)}\n{result.stderr}"
    return exe


def harness_source() -> str:
    """The harness; its decoders have the vectors' receiver id and the default RGB_MAX_PEERS."""
    source = HARNESS.replace("PRINT_MESSAGE", print_message_source())
    source = source.replace("RECEIVER_BOOT_ID", f"{TEST_BOOT_ID}u")
    return source.replace("RECEIVER_ID", str(RECEIVER_ID))


def fuzz_corpus(count: int, seed: int) -> list[bytes]:
    """Random bytes, and valid frames (every message, signed with the test key, another key,
    or unsigned) with random payloads, then mutated: bit flips, cuts, extensions, header edits
    with the CRC (and tag) recomputed so the frame reaches the deeper checks."""
    rng = random.Random(seed)
    specs = list(MESSAGES.values())
    corpus = []
    for i in range(count):
        if rng.random() < 0.1:
            corpus.append(rng.randbytes(rng.randrange(0, 2 * schema.MAX_FRAME_BYTES)))
            continue
        spec = rng.choice(specs)
        # The vehicle key (right for Hello and Identity), the boot's session key (right for the
        # rest), another vehicle's key, or none.
        key = rng.choice((None, TEST_KEY, SESSION_KEY, SESSION_KEY, OTHER_KEY))
        monotone = rng.random() < 0.7
        fields = dict(
            # Mostly three senders; sometimes the decoder's own id (REFLECTED) or any id, so
            # the decoders' tables fill and new senders meet TOO_MANY_SENDERS.
            sender_id=rng.choice((1, 2, 3) * 6 + (RECEIVER_ID, rng.randrange(256))),
            sequence=i if monotone else rng.randrange(2**32),
            timestamp_us=10 * i if monotone else rng.randrange(2**64),
        )
        payload = rng.randbytes(spec.size)
        roll = rng.random()
        if roll < 0.15:  # header edits behind a valid CRC and tag
            frame = raw_frame(
                rng.choice((spec.msg_id, rng.randrange(256))),
                payload[: rng.randrange(spec.size + 1)] if rng.random() < 0.3 else payload,
                key=key,
                flags=rng.choice((None, rng.randrange(256))),
                version=rng.choice((schema.PROTOCOL_VERSION, rng.randrange(256))),
                payload_len=rng.choice((None, rng.randrange(256))),
                **fields,
            )
        else:
            frame = bytearray(raw_frame(spec.msg_id, payload, key=key, **fields))
            if roll < 0.45:
                for _ in range(rng.randrange(1, 4)):
                    frame[rng.randrange(len(frame))] ^= 1 << rng.randrange(8)
            elif roll < 0.6:
                frame = frame[: rng.randrange(len(frame) + 1)]
            elif roll < 0.7:
                frame += rng.randbytes(rng.randrange(1, 40))
            frame = bytes(frame)
        corpus.append(frame)
    return corpus


def write_corpus(corpus: list[bytes], path: Path) -> None:
    with path.open("wb") as handle:
        for frame in corpus:
            handle.write(len(frame).to_bytes(2, "little") + frame)


def firmware_example() -> str:
    """The C sketch in FIRMWARE.md (its first ```c block)."""
    text = (C_DIR.parent / "FIRMWARE.md").read_text()
    start = text.index("```c\n") + len("```c\n")
    return text[start : text.index("```", start)]


SCENARIO = r"""
#include <stdio.h>
#include <string.h>
#include "rgblimp_protocol.h"

void device_init(uint8_t vehicle_id, const uint8_t key[RGB_KEY_BYTES], uint32_t random);
void device_on_frame(const uint8_t *data, size_t len);
void device_tick(void);

static uint64_t clock_us = 5000;
static uint8_t key[RGB_KEY_BYTES];
static rgb_codec_t station, stranger;
static uint8_t last_frame[RGB_MAX_FRAME_BYTES], recorded[RGB_MAX_FRAME_BYTES];
static size_t last_len, recorded_len;

uint64_t board_time_us(void) { return clock_us; }
void board_apply(float thrust_gf, float delta_x_mm, float delta_y_mm)
{
    (void)thrust_gf; (void)delta_x_mm; (void)delta_y_mm;
}

void board_send(const uint8_t *frame, size_t len)
{
    rgb_header_t h;
    rgb_message_t m;
    int status = rgb_decode(&station, frame, len, &h, &m);
    if (status != RGB_OK) {
        printf("undecodable %s\n", rgb_reject_name(status));
        return;
    }
    switch (m.msg_id) {
    case RGB_MSG_IDENTITY:
        printf("Identity boot_id=%lu nonce=%lu\n", (unsigned long)m.body.identity.boot_id,
               (unsigned long)m.body.identity.hello_nonce);
        break;
    case RGB_MSG_ACK:
        printf("Ack %s\n", rgb_message_name(m.body.ack.command_msg_id));
        break;
    case RGB_MSG_NACK:
        printf("Nack %s %d\n", rgb_message_name(m.body.nack.command_msg_id), m.body.nack.reason);
        break;
    case RGB_MSG_TELEMETRY: {
        const rgb_telemetry_t *t = &m.body.telemetry;
        printf("Telemetry state=%d watchdog=%d thrust=%g dx=%g dy=%g replay=%d unsigned=%d"
               " bad_tag=%d\n", t->state, t->watchdog, (double)t->thrust_gf,
               (double)t->delta_x_mm, (double)t->delta_y_mm,
               t->rejected_counts[RGB_REJECT_REPLAY - 1],
               t->rejected_counts[RGB_REJECT_UNSIGNED - 1],
               t->rejected_counts[RGB_REJECT_BAD_TAG - 1]);
        break;
    }
    case RGB_MSG_HEARTBEAT:
        break;
    default:
        printf("unexpected %s\n", rgb_message_name(m.msg_id));
    }
}

static void from_station(uint8_t msg_id, rgb_codec_t *codec, rgb_message_t *m)
{
    m->msg_id = msg_id;
    if (rgb_encode(codec, m, clock_us, last_frame, sizeof last_frame, &last_len) != RGB_OK) {
        printf("encode failed\n");
        return;
    }
    device_on_frame(last_frame, last_len);
}

static void command(uint8_t msg_id)
{
    rgb_message_t m;
    memset(&m, 0, sizeof m);
    from_station(msg_id, &station, &m);
}

static void setpoint(float thrust_gf, float dx, float dy, uint16_t valid_ms)
{
    rgb_message_t m;
    m.body.setpoint.thrust_gf = thrust_gf;
    m.body.setpoint.delta_x_mm = dx;
    m.body.setpoint.delta_y_mm = dy;
    m.body.setpoint.valid_for_ms = valid_ms;
    from_station(RGB_MSG_SETPOINT, &station, &m);
}

int main(void)
{
    rgb_message_t m;
    int i;
    for (i = 0; i < RGB_KEY_BYTES; i++)
        key[i] = (uint8_t)(7 * i + 1);
    rgb_codec_init(&station, 1, key);
    rgb_codec_init(&stranger, 1, NULL);
    device_init(42, key, 0xB007u);
    rgb_codec_bind(&station, 0xB007u);           /* as on the Identity answering a Hello */
    device_tick();                               /* never heard the station */
    command(RGB_MSG_ARM);                        /* refused: no heartbeat */
    command(RGB_MSG_HEARTBEAT);
    setpoint(10.0f, 5.0f, -5.0f, 100);           /* refused: not armed */
    command(RGB_MSG_ARM);
    setpoint(99.0f, 60.0f, -50.0f, 100);         /* clamped: 15 gf, +-45 mm */
    device_tick();
    setpoint(10.0f, 5.0f, -5.0f, 100);
    device_tick();                               /* applied */
    clock_us += 150000;
    command(RGB_MSG_HEARTBEAT);
    device_tick();                               /* setpoint expired: thrust cut, mass neutral */
    setpoint(10.0f, 0.0f, 0.0f, 0);              /* valid for 0 ms: out of range */
    command(RGB_MSG_RELEASE);
    setpoint(8.0f, 0.0f, 10.0f, 60000);          /* valid_for capped at 250 ms */
    clock_us += 200000;
    device_tick();
    clock_us += 100000;
    device_tick();
    clock_us += 1100000;                         /* no heartbeat for 1.4 s */
    device_tick();
    command(RGB_MSG_HEARTBEAT);
    command(RGB_MSG_ABORT);
    command(RGB_MSG_ARM);                        /* refused: aborted */
    command(RGB_MSG_DISARM);                     /* refused: aborted */
    command(RGB_MSG_RESET_ABORT);
    device_on_frame(last_frame, last_len);       /* the same frame again: a replay */
    memset(&m, 0, sizeof m);
    from_station(RGB_MSG_ARM, &stranger, &m);    /* unsigned */
    m.body.hello.nonce = 77;
    from_station(RGB_MSG_HELLO, &station, &m);
    device_tick();
    /* A frame recorded in this boot, replayed after a reboot, moves nothing. */
    command(RGB_MSG_HEARTBEAT);
    memset(&m, 0, sizeof m);
    m.msg_id = RGB_MSG_ARM;
    if (rgb_encode(&station, &m, clock_us, recorded, sizeof recorded, &recorded_len) != RGB_OK)
        printf("encode failed\n");
    rgb_reset_peer(&station, 42);                /* the station learns of the reboot (Hello) */
    rgb_codec_bind(&station, 0xB008u);
    device_init(42, key, 0xB008u);               /* reboot: new boot id, empty sender table */
    device_on_frame(recorded, recorded_len);     /* another boot's session: BAD_TAG */
    device_tick();
    return 0;
}
"""

SCENARIO_EXPECTED = [
    "Identity boot_id=45063 nonce=0",
    "Telemetry state=0 watchdog=2 thrust=0 dx=0 dy=0 replay=0 unsigned=0 bad_tag=0",
    "Nack Arm 2",
    "Nack Setpoint 1",
    "Ack Arm",
    "Telemetry state=1 watchdog=0 thrust=15 dx=45 dy=-45 replay=0 unsigned=0 bad_tag=0",
    "Telemetry state=1 watchdog=0 thrust=10 dx=5 dy=-5 replay=0 unsigned=0 bad_tag=0",
    "Telemetry state=1 watchdog=1 thrust=0 dx=0 dy=0 replay=0 unsigned=0 bad_tag=0",
    "Nack Setpoint 5",
    "Ack Release",
    "Telemetry state=2 watchdog=0 thrust=8 dx=0 dy=10 replay=0 unsigned=0 bad_tag=0",
    "Telemetry state=2 watchdog=1 thrust=0 dx=0 dy=0 replay=0 unsigned=0 bad_tag=0",
    "Telemetry state=0 watchdog=2 thrust=0 dx=0 dy=0 replay=0 unsigned=0 bad_tag=0",
    "Ack Abort",
    "Nack Arm 3",
    "Nack Disarm 3",
    "Ack ResetAbort",
    "Identity boot_id=45063 nonce=77",
    "Telemetry state=0 watchdog=0 thrust=0 dx=0 dy=0 replay=1 unsigned=1 bad_tag=0",
    "Identity boot_id=45064 nonce=0",
    "Telemetry state=0 watchdog=0 thrust=0 dx=0 dy=0 replay=1 unsigned=1 bad_tag=1",
]
