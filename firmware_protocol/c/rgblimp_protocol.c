/*
 * rgblimp_protocol.c - framing, CRC-32, SHA-256/HMAC and the replay window of the RGBlimp
 * protocol (C99, no heap, no platform calls). Message layouts are generated; see the header.
 */
#include "rgblimp_protocol.h"

#include <string.h>

/* ---- little-endian helpers (no alignment or endianness assumptions) ---- */

static void rgb_put_u16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
}

static void rgb_put_u32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
    p[2] = (uint8_t)(v >> 16);
    p[3] = (uint8_t)(v >> 24);
}

static void rgb_put_u64(uint8_t *p, uint64_t v)
{
    rgb_put_u32(p, (uint32_t)v);
    rgb_put_u32(p + 4, (uint32_t)(v >> 32));
}

static uint16_t rgb_get_u16(const uint8_t *p)
{
    return (uint16_t)(p[0] | (p[1] << 8));
}

static uint32_t rgb_get_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

static uint64_t rgb_get_u64(const uint8_t *p)
{
    return (uint64_t)rgb_get_u32(p) | ((uint64_t)rgb_get_u32(p + 4) << 32);
}

static void rgb_put_f32(uint8_t *p, float v)
{
    uint32_t bits;
    memcpy(&bits, &v, sizeof bits);
    rgb_put_u32(p, bits);
}

static float rgb_get_f32(const uint8_t *p)
{
    uint32_t bits = rgb_get_u32(p);
    float v;
    memcpy(&v, &bits, sizeof v);
    return v;
}

static int rgb_f32_is_finite(float v)
{
    uint32_t bits;
    memcpy(&bits, &v, sizeof bits);
    return (bits & 0x7f800000u) != 0x7f800000u;
}

/* ---- CRC-32/ISO-HDLC (reflected 0xEDB88320), nibble table: 64 bytes of flash ---- */

static const uint32_t rgb_crc_nibble[16] = {
    0x00000000u, 0x1db71064u, 0x3b6e20c8u, 0x26d930acu, 0x76dc4190u, 0x6b6b51f4u,
    0x4db26158u, 0x5005713cu, 0xedb88320u, 0xf00f9344u, 0xd6d6a3e8u, 0xcb61b38cu,
    0x9b64c2b0u, 0x86d3d2d4u, 0xa00ae278u, 0xbdbdf21cu,
};

uint32_t rgb_crc32(uint32_t seed, const uint8_t *data, size_t len)
{
    uint32_t crc = ~seed;
    size_t i;
    for (i = 0; i < len; i++) {
        crc ^= data[i];
        crc = (crc >> 4) ^ rgb_crc_nibble[crc & 0x0fu];
        crc = (crc >> 4) ^ rgb_crc_nibble[crc & 0x0fu];
    }
    return ~crc;
}

/* ---- SHA-256 (FIPS 180-4) ---- */

static const uint32_t rgb_sha256_k[64] = {
    0x428a2f98u, 0x71374491u, 0xb5c0fbcfu, 0xe9b5dba5u, 0x3956c25bu, 0x59f111f1u, 0x923f82a4u,
    0xab1c5ed5u, 0xd807aa98u, 0x12835b01u, 0x243185beu, 0x550c7dc3u, 0x72be5d74u, 0x80deb1feu,
    0x9bdc06a7u, 0xc19bf174u, 0xe49b69c1u, 0xefbe4786u, 0x0fc19dc6u, 0x240ca1ccu, 0x2de92c6fu,
    0x4a7484aau, 0x5cb0a9dcu, 0x76f988dau, 0x983e5152u, 0xa831c66du, 0xb00327c8u, 0xbf597fc7u,
    0xc6e00bf3u, 0xd5a79147u, 0x06ca6351u, 0x14292967u, 0x27b70a85u, 0x2e1b2138u, 0x4d2c6dfcu,
    0x53380d13u, 0x650a7354u, 0x766a0abbu, 0x81c2c92eu, 0x92722c85u, 0xa2bfe8a1u, 0xa81a664bu,
    0xc24b8b70u, 0xc76c51a3u, 0xd192e819u, 0xd6990624u, 0xf40e3585u, 0x106aa070u, 0x19a4c116u,
    0x1e376c08u, 0x2748774cu, 0x34b0bcb5u, 0x391c0cb3u, 0x4ed8aa4au, 0x5b9cca4fu, 0x682e6ff3u,
    0x748f82eeu, 0x78a5636fu, 0x84c87814u, 0x8cc70208u, 0x90befffau, 0xa4506cebu, 0xbef9a3f7u,
    0xc67178f2u,
};

#define RGB_ROTR(x, n) (((x) >> (n)) | ((x) << (32 - (n))))

static void rgb_sha256_block(uint32_t h[8], const uint8_t block[64])
{
    uint32_t w[64];
    uint32_t a, b, c, d, e, f, g, hh, t1, t2;
    int i;
    for (i = 0; i < 16; i++)
        w[i] = ((uint32_t)block[4 * i] << 24) | ((uint32_t)block[4 * i + 1] << 16)
               | ((uint32_t)block[4 * i + 2] << 8) | (uint32_t)block[4 * i + 3];
    for (i = 16; i < 64; i++) {
        uint32_t s0 = RGB_ROTR(w[i - 15], 7) ^ RGB_ROTR(w[i - 15], 18) ^ (w[i - 15] >> 3);
        uint32_t s1 = RGB_ROTR(w[i - 2], 17) ^ RGB_ROTR(w[i - 2], 19) ^ (w[i - 2] >> 10);
        w[i] = w[i - 16] + s0 + w[i - 7] + s1;
    }
    a = h[0]; b = h[1]; c = h[2]; d = h[3]; e = h[4]; f = h[5]; g = h[6]; hh = h[7];
    for (i = 0; i < 64; i++) {
        t1 = hh + (RGB_ROTR(e, 6) ^ RGB_ROTR(e, 11) ^ RGB_ROTR(e, 25)) + ((e & f) ^ (~e & g))
             + rgb_sha256_k[i] + w[i];
        t2 = (RGB_ROTR(a, 2) ^ RGB_ROTR(a, 13) ^ RGB_ROTR(a, 22)) + ((a & b) ^ (a & c) ^ (b & c));
        hh = g; g = f; f = e; e = d + t1; d = c; c = b; b = a; a = t1 + t2;
    }
    h[0] += a; h[1] += b; h[2] += c; h[3] += d; h[4] += e; h[5] += f; h[6] += g; h[7] += hh;
}

void rgb_sha256_init(rgb_sha256_t *s)
{
    static const uint32_t iv[8] = {0x6a09e667u, 0xbb67ae85u, 0x3c6ef372u, 0xa54ff53au,
                                   0x510e527fu, 0x9b05688cu, 0x1f83d9abu, 0x5be0cd19u};
    memcpy(s->state, iv, sizeof iv);
    s->length_bytes = 0;
    s->used = 0;
}

void rgb_sha256_update(rgb_sha256_t *s, const uint8_t *data, size_t len)
{
    s->length_bytes += len;
    while (len > 0) {
        size_t take = 64 - s->used;
        if (take > len)
            take = len;
        memcpy(s->block + s->used, data, take);
        s->used += take;
        data += take;
        len -= take;
        if (s->used == 64) {
            rgb_sha256_block(s->state, s->block);
            s->used = 0;
        }
    }
}

void rgb_sha256_final(rgb_sha256_t *s, uint8_t digest[32])
{
    uint64_t bits = s->length_bytes * 8u;
    int i;
    s->block[s->used++] = 0x80;
    if (s->used > 56) {
        memset(s->block + s->used, 0, 64 - s->used);
        rgb_sha256_block(s->state, s->block);
        s->used = 0;
    }
    memset(s->block + s->used, 0, 56 - s->used);
    for (i = 0; i < 8; i++)
        s->block[56 + i] = (uint8_t)(bits >> (56 - 8 * i));
    rgb_sha256_block(s->state, s->block);
    for (i = 0; i < 8; i++) {
        digest[4 * i] = (uint8_t)(s->state[i] >> 24);
        digest[4 * i + 1] = (uint8_t)(s->state[i] >> 16);
        digest[4 * i + 2] = (uint8_t)(s->state[i] >> 8);
        digest[4 * i + 3] = (uint8_t)s->state[i];
    }
}

static void rgb_hmac_pads(const uint8_t *key, size_t key_len, rgb_sha256_t *inner,
                          rgb_sha256_t *outer)
{
    uint8_t block[64];
    uint8_t hashed[32];
    size_t i;
    if (key_len > 64) {
        rgb_sha256_init(inner);
        rgb_sha256_update(inner, key, key_len);
        rgb_sha256_final(inner, hashed);
        key = hashed;
        key_len = 32;
    }
    memset(block, 0, sizeof block);
    memcpy(block, key, key_len);
    for (i = 0; i < 64; i++)
        block[i] ^= 0x36u;
    rgb_sha256_init(inner);
    rgb_sha256_update(inner, block, 64);
    for (i = 0; i < 64; i++)
        block[i] ^= 0x36u ^ 0x5cu;
    rgb_sha256_init(outer);
    rgb_sha256_update(outer, block, 64);
    memset(block, 0, sizeof block);
}

static void rgb_hmac_finish(const rgb_sha256_t *inner_pad, const rgb_sha256_t *outer_pad,
                            const uint8_t *data, size_t len, uint8_t mac[32])
{
    rgb_sha256_t s = *inner_pad;
    uint8_t inner[32];
    rgb_sha256_update(&s, data, len);
    rgb_sha256_final(&s, inner);
    s = *outer_pad;
    rgb_sha256_update(&s, inner, sizeof inner);
    rgb_sha256_final(&s, mac);
}

void rgb_hmac_sha256(const uint8_t *key, size_t key_len, const uint8_t *data, size_t len,
                     uint8_t mac[32])
{
    rgb_sha256_t inner, outer;
    rgb_hmac_pads(key, key_len, &inner, &outer);
    rgb_hmac_finish(&inner, &outer, data, len, mac);
}

/* ---- generated message layouts ---- */

/* ---- BEGIN GENERATED by `python -m firmware_protocol.gen_c`: do not edit ---- */
static int rgb_payload_size(uint8_t msg_id)
{
    switch (msg_id) {
    case RGB_MSG_HELLO: return RGB_MSG_HELLO_SIZE;
    case RGB_MSG_HEARTBEAT: return RGB_MSG_HEARTBEAT_SIZE;
    case RGB_MSG_SETPOINT: return RGB_MSG_SETPOINT_SIZE;
    case RGB_MSG_ARM: return RGB_MSG_ARM_SIZE;
    case RGB_MSG_DISARM: return RGB_MSG_DISARM_SIZE;
    case RGB_MSG_RELEASE: return RGB_MSG_RELEASE_SIZE;
    case RGB_MSG_ABORT: return RGB_MSG_ABORT_SIZE;
    case RGB_MSG_RESET_ABORT: return RGB_MSG_RESET_ABORT_SIZE;
    case RGB_MSG_IDENTITY: return RGB_MSG_IDENTITY_SIZE;
    case RGB_MSG_TELEMETRY: return RGB_MSG_TELEMETRY_SIZE;
    case RGB_MSG_ACK: return RGB_MSG_ACK_SIZE;
    case RGB_MSG_NACK: return RGB_MSG_NACK_SIZE;
    default: return -1;
    }
}

const char *rgb_message_name(uint8_t msg_id)
{
    switch (msg_id) {
    case RGB_MSG_HELLO: return "Hello";
    case RGB_MSG_HEARTBEAT: return "Heartbeat";
    case RGB_MSG_SETPOINT: return "Setpoint";
    case RGB_MSG_ARM: return "Arm";
    case RGB_MSG_DISARM: return "Disarm";
    case RGB_MSG_RELEASE: return "Release";
    case RGB_MSG_ABORT: return "Abort";
    case RGB_MSG_RESET_ABORT: return "ResetAbort";
    case RGB_MSG_IDENTITY: return "Identity";
    case RGB_MSG_TELEMETRY: return "Telemetry";
    case RGB_MSG_ACK: return "Ack";
    case RGB_MSG_NACK: return "Nack";
    default: return "unknown";
    }
}

const char *rgb_reject_name(int reason)
{
    switch (reason) {
    case RGB_OK: return "OK";
    case RGB_REJECT_BAD_MAGIC: return "BAD_MAGIC";
    case RGB_REJECT_BAD_VERSION: return "BAD_VERSION";
    case RGB_REJECT_UNKNOWN_MESSAGE: return "UNKNOWN_MESSAGE";
    case RGB_REJECT_TOO_SHORT: return "TOO_SHORT";
    case RGB_REJECT_TOO_LONG: return "TOO_LONG";
    case RGB_REJECT_LENGTH_MISMATCH: return "LENGTH_MISMATCH";
    case RGB_REJECT_CRC_MISMATCH: return "CRC_MISMATCH";
    case RGB_REJECT_UNSIGNED: return "UNSIGNED";
    case RGB_REJECT_BAD_TAG: return "BAD_TAG";
    case RGB_REJECT_REPLAY: return "REPLAY";
    case RGB_REJECT_BAD_PAYLOAD: return "BAD_PAYLOAD";
    case RGB_REJECT_BAD_FLAGS: return "BAD_FLAGS";
    case RGB_REJECT_REFLECTED: return "REFLECTED";
    case RGB_REJECT_TOO_MANY_SENDERS: return "TOO_MANY_SENDERS";
    default: return "UNKNOWN_STATUS";
    }
}

/* Payload bytes of m into out (RGB_MAX_PAYLOAD_BYTES available); size, or -1 when
   a value may not go on the wire (non-finite float, enum not a member, unknown id). */
static int rgb_pack_payload(const rgb_message_t *m, uint8_t *out)
{
    switch (m->msg_id) {
    case RGB_MSG_HELLO: {
        const rgb_hello_t *p = &m->body.hello;
        rgb_put_u32(out + 0, p->nonce);
        return RGB_MSG_HELLO_SIZE;
    }
    case RGB_MSG_HEARTBEAT: {
        const rgb_heartbeat_t *p = &m->body.heartbeat;
        rgb_put_u32(out + 0, p->echo_sequence);
        rgb_put_u64(out + 4, p->echo_timestamp_us);
        rgb_put_u32(out + 12, p->echo_delay_us);
        return RGB_MSG_HEARTBEAT_SIZE;
    }
    case RGB_MSG_SETPOINT: {
        const rgb_setpoint_t *p = &m->body.setpoint;
        if (!rgb_f32_is_finite(p->thrust_gf)
            || !rgb_f32_is_finite(p->delta_x_mm)
            || !rgb_f32_is_finite(p->delta_y_mm))
            return -1;
        rgb_put_f32(out + 0, p->thrust_gf);
        rgb_put_f32(out + 4, p->delta_x_mm);
        rgb_put_f32(out + 8, p->delta_y_mm);
        rgb_put_u16(out + 12, p->valid_for_ms);
        return RGB_MSG_SETPOINT_SIZE;
    }
    case RGB_MSG_ARM: {
        (void)out;
        return RGB_MSG_ARM_SIZE;
    }
    case RGB_MSG_DISARM: {
        (void)out;
        return RGB_MSG_DISARM_SIZE;
    }
    case RGB_MSG_RELEASE: {
        (void)out;
        return RGB_MSG_RELEASE_SIZE;
    }
    case RGB_MSG_ABORT: {
        (void)out;
        return RGB_MSG_ABORT_SIZE;
    }
    case RGB_MSG_RESET_ABORT: {
        (void)out;
        return RGB_MSG_RESET_ABORT_SIZE;
    }
    case RGB_MSG_IDENTITY: {
        const rgb_identity_t *p = &m->body.identity;
        rgb_put_u32(out + 0, p->device_id);
        rgb_put_u32(out + 4, p->firmware_version);
        out[8] = p->protocol_version;
        rgb_put_u32(out + 9, p->capabilities);
        rgb_put_u32(out + 13, p->boot_id);
        rgb_put_u32(out + 17, p->hello_nonce);
        return RGB_MSG_IDENTITY_SIZE;
    }
    case RGB_MSG_TELEMETRY: {
        const rgb_telemetry_t *p = &m->body.telemetry;
        if ((p->state != 0u && p->state != 1u && p->state != 2u && p->state != 3u)
            || (p->watchdog != 0u && p->watchdog != 1u && p->watchdog != 2u)
            || !rgb_f32_is_finite(p->thrust_gf)
            || !rgb_f32_is_finite(p->delta_x_mm)
            || !rgb_f32_is_finite(p->delta_y_mm)
            || !rgb_f32_is_finite(p->battery_v)
            || !rgb_f32_is_finite(p->roll_rad)
            || !rgb_f32_is_finite(p->pitch_rad)
            || !rgb_f32_is_finite(p->yaw_rad)
            || !rgb_f32_is_finite(p->p_radps)
            || !rgb_f32_is_finite(p->q_radps)
            || !rgb_f32_is_finite(p->r_radps))
            return -1;
        out[0] = p->state;
        out[1] = p->watchdog;
        rgb_put_f32(out + 2, p->thrust_gf);
        rgb_put_f32(out + 6, p->delta_x_mm);
        rgb_put_f32(out + 10, p->delta_y_mm);
        rgb_put_f32(out + 14, p->battery_v);
        rgb_put_f32(out + 18, p->roll_rad);
        rgb_put_f32(out + 22, p->pitch_rad);
        rgb_put_f32(out + 26, p->yaw_rad);
        rgb_put_f32(out + 30, p->p_radps);
        rgb_put_f32(out + 34, p->q_radps);
        rgb_put_f32(out + 38, p->r_radps);
        rgb_put_u32(out + 42, p->last_setpoint_seq);
        rgb_put_u16(out + 46, p->setpoint_age_ms);
        rgb_put_u16(out + 48, p->heartbeat_age_ms);
        rgb_put_u16(out + 50, p->rejected_counts[0]);
        rgb_put_u16(out + 52, p->rejected_counts[1]);
        rgb_put_u16(out + 54, p->rejected_counts[2]);
        rgb_put_u16(out + 56, p->rejected_counts[3]);
        rgb_put_u16(out + 58, p->rejected_counts[4]);
        rgb_put_u16(out + 60, p->rejected_counts[5]);
        rgb_put_u16(out + 62, p->rejected_counts[6]);
        rgb_put_u16(out + 64, p->rejected_counts[7]);
        rgb_put_u16(out + 66, p->rejected_counts[8]);
        rgb_put_u16(out + 68, p->rejected_counts[9]);
        rgb_put_u16(out + 70, p->rejected_counts[10]);
        rgb_put_u16(out + 72, p->rejected_counts[11]);
        rgb_put_u16(out + 74, p->rejected_counts[12]);
        rgb_put_u16(out + 76, p->rejected_counts[13]);
        return RGB_MSG_TELEMETRY_SIZE;
    }
    case RGB_MSG_ACK: {
        const rgb_ack_t *p = &m->body.ack;
        out[0] = p->command_msg_id;
        rgb_put_u32(out + 1, p->command_seq);
        return RGB_MSG_ACK_SIZE;
    }
    case RGB_MSG_NACK: {
        const rgb_nack_t *p = &m->body.nack;
        if ((p->reason != 1u && p->reason != 2u && p->reason != 3u && p->reason != 4u && p->reason != 5u && p->reason != 6u && p->reason != 7u))
            return -1;
        out[0] = p->command_msg_id;
        rgb_put_u32(out + 1, p->command_seq);
        out[5] = p->reason;
        return RGB_MSG_NACK_SIZE;
    }
    default: return -1;
    }
}

/* The message of id msg_id from its payload (exactly its size, checked by the caller);
   RGB_REJECT_BAD_PAYLOAD when a value is not allowed. */
static int rgb_unpack_payload(uint8_t msg_id, const uint8_t *in, rgb_message_t *m)
{
    m->msg_id = msg_id;
    switch (msg_id) {
    case RGB_MSG_HELLO: {
        rgb_hello_t *p = &m->body.hello;
        p->nonce = rgb_get_u32(in + 0);
        return RGB_OK;
    }
    case RGB_MSG_HEARTBEAT: {
        rgb_heartbeat_t *p = &m->body.heartbeat;
        p->echo_sequence = rgb_get_u32(in + 0);
        p->echo_timestamp_us = rgb_get_u64(in + 4);
        p->echo_delay_us = rgb_get_u32(in + 12);
        return RGB_OK;
    }
    case RGB_MSG_SETPOINT: {
        rgb_setpoint_t *p = &m->body.setpoint;
        p->thrust_gf = rgb_get_f32(in + 0);
        p->delta_x_mm = rgb_get_f32(in + 4);
        p->delta_y_mm = rgb_get_f32(in + 8);
        p->valid_for_ms = rgb_get_u16(in + 12);
        if (!rgb_f32_is_finite(p->thrust_gf)
            || !rgb_f32_is_finite(p->delta_x_mm)
            || !rgb_f32_is_finite(p->delta_y_mm))
            return RGB_REJECT_BAD_PAYLOAD;
        return RGB_OK;
    }
    case RGB_MSG_ARM: {
        (void)in;
        m->body.none = 0;
        return RGB_OK;
    }
    case RGB_MSG_DISARM: {
        (void)in;
        m->body.none = 0;
        return RGB_OK;
    }
    case RGB_MSG_RELEASE: {
        (void)in;
        m->body.none = 0;
        return RGB_OK;
    }
    case RGB_MSG_ABORT: {
        (void)in;
        m->body.none = 0;
        return RGB_OK;
    }
    case RGB_MSG_RESET_ABORT: {
        (void)in;
        m->body.none = 0;
        return RGB_OK;
    }
    case RGB_MSG_IDENTITY: {
        rgb_identity_t *p = &m->body.identity;
        p->device_id = rgb_get_u32(in + 0);
        p->firmware_version = rgb_get_u32(in + 4);
        p->protocol_version = in[8];
        p->capabilities = rgb_get_u32(in + 9);
        p->boot_id = rgb_get_u32(in + 13);
        p->hello_nonce = rgb_get_u32(in + 17);
        return RGB_OK;
    }
    case RGB_MSG_TELEMETRY: {
        rgb_telemetry_t *p = &m->body.telemetry;
        p->state = in[0];
        p->watchdog = in[1];
        p->thrust_gf = rgb_get_f32(in + 2);
        p->delta_x_mm = rgb_get_f32(in + 6);
        p->delta_y_mm = rgb_get_f32(in + 10);
        p->battery_v = rgb_get_f32(in + 14);
        p->roll_rad = rgb_get_f32(in + 18);
        p->pitch_rad = rgb_get_f32(in + 22);
        p->yaw_rad = rgb_get_f32(in + 26);
        p->p_radps = rgb_get_f32(in + 30);
        p->q_radps = rgb_get_f32(in + 34);
        p->r_radps = rgb_get_f32(in + 38);
        p->last_setpoint_seq = rgb_get_u32(in + 42);
        p->setpoint_age_ms = rgb_get_u16(in + 46);
        p->heartbeat_age_ms = rgb_get_u16(in + 48);
        p->rejected_counts[0] = rgb_get_u16(in + 50);
        p->rejected_counts[1] = rgb_get_u16(in + 52);
        p->rejected_counts[2] = rgb_get_u16(in + 54);
        p->rejected_counts[3] = rgb_get_u16(in + 56);
        p->rejected_counts[4] = rgb_get_u16(in + 58);
        p->rejected_counts[5] = rgb_get_u16(in + 60);
        p->rejected_counts[6] = rgb_get_u16(in + 62);
        p->rejected_counts[7] = rgb_get_u16(in + 64);
        p->rejected_counts[8] = rgb_get_u16(in + 66);
        p->rejected_counts[9] = rgb_get_u16(in + 68);
        p->rejected_counts[10] = rgb_get_u16(in + 70);
        p->rejected_counts[11] = rgb_get_u16(in + 72);
        p->rejected_counts[12] = rgb_get_u16(in + 74);
        p->rejected_counts[13] = rgb_get_u16(in + 76);
        if ((p->state != 0u && p->state != 1u && p->state != 2u && p->state != 3u)
            || (p->watchdog != 0u && p->watchdog != 1u && p->watchdog != 2u)
            || !rgb_f32_is_finite(p->thrust_gf)
            || !rgb_f32_is_finite(p->delta_x_mm)
            || !rgb_f32_is_finite(p->delta_y_mm)
            || !rgb_f32_is_finite(p->battery_v)
            || !rgb_f32_is_finite(p->roll_rad)
            || !rgb_f32_is_finite(p->pitch_rad)
            || !rgb_f32_is_finite(p->yaw_rad)
            || !rgb_f32_is_finite(p->p_radps)
            || !rgb_f32_is_finite(p->q_radps)
            || !rgb_f32_is_finite(p->r_radps))
            return RGB_REJECT_BAD_PAYLOAD;
        return RGB_OK;
    }
    case RGB_MSG_ACK: {
        rgb_ack_t *p = &m->body.ack;
        p->command_msg_id = in[0];
        p->command_seq = rgb_get_u32(in + 1);
        return RGB_OK;
    }
    case RGB_MSG_NACK: {
        rgb_nack_t *p = &m->body.nack;
        p->command_msg_id = in[0];
        p->command_seq = rgb_get_u32(in + 1);
        p->reason = in[5];
        if ((p->reason != 1u && p->reason != 2u && p->reason != 3u && p->reason != 4u && p->reason != 5u && p->reason != 6u && p->reason != 7u))
            return RGB_REJECT_BAD_PAYLOAD;
        return RGB_OK;
    }
    default: return RGB_REJECT_UNKNOWN_MESSAGE;
    }
}
/* ---- END GENERATED ---- */

/* ---- codec ---- */

void rgb_codec_init(rgb_codec_t *codec, uint8_t sender_id, const uint8_t *key)
{
    memset(codec, 0, sizeof *codec);
    codec->sender_id = sender_id;
    if (key != NULL) {
        codec->has_key = 1;
        rgb_hmac_pads(key, RGB_KEY_BYTES, &codec->hmac_inner, &codec->hmac_outer);
    }
}

void rgb_codec_bind(rgb_codec_t *codec, uint32_t boot_id)
{
    static const uint8_t label[] = {'R', 'G', 'B', 'L', 'I', 'M', 'P', '-', 'B', 'O', 'O', 'T'};
    uint8_t input[sizeof label + 4];
    uint8_t session_key[32];
    size_t i;
    codec->boot_id = boot_id;
    if (!codec->has_key)
        return;
    memcpy(input, label, sizeof label);
    rgb_put_u32(input + sizeof label, boot_id);
    rgb_hmac_finish(&codec->hmac_inner, &codec->hmac_outer, input, sizeof input, session_key);
    rgb_hmac_pads(session_key, sizeof session_key, &codec->session_inner, &codec->session_outer);
    for (i = 0; i < sizeof session_key; i++) /* no copy of the key left on the stack */
        ((volatile uint8_t *)session_key)[i] = 0;
    codec->has_session = 1;
}

int rgb_session_free(uint8_t msg_id)
{
    return msg_id == RGB_MSG_HELLO || msg_id == RGB_MSG_IDENTITY;
}

/* The pads that sign (and verify) msg_id: the vehicle key's, a session's, or NULL (none yet). */
static void rgb_pads_for(const rgb_codec_t *codec, uint8_t msg_id, const rgb_sha256_t **inner,
                         const rgb_sha256_t **outer)
{
    if (rgb_session_free(msg_id)) {
        *inner = &codec->hmac_inner;
        *outer = &codec->hmac_outer;
    } else if (codec->has_session) {
        *inner = &codec->session_inner;
        *outer = &codec->session_outer;
    } else {
        *inner = *outer = NULL;
    }
}

int rgb_encode_frame(const rgb_codec_t *codec, const rgb_message_t *m, uint32_t sequence,
                     uint64_t timestamp_us, uint8_t *out, size_t out_cap, size_t *out_len)
{
    uint8_t frame[RGB_MAX_FRAME_BYTES];
    uint8_t mac[32];
    const rgb_sha256_t *inner, *outer;
    int payload_len;
    size_t len;
    if (codec == NULL || m == NULL || out == NULL || out_len == NULL)
        return RGB_ERR_ARGUMENT;
    if (rgb_payload_size(m->msg_id) < 0)
        return RGB_ERR_ARGUMENT;
    rgb_pads_for(codec, m->msg_id, &inner, &outer);
    if (codec->has_key && inner == NULL)
        return RGB_ERR_NO_SESSION;
    payload_len = rgb_pack_payload(m, frame + RGB_HEADER_BYTES);
    if (payload_len < 0)
        return RGB_ERR_VALUE;
    frame[0] = RGB_MAGIC_0;
    frame[1] = RGB_MAGIC_1;
    frame[2] = RGB_PROTOCOL_VERSION;
    frame[3] = codec->has_key ? RGB_FLAG_SIGNED : 0u;
    frame[4] = m->msg_id;
    frame[5] = codec->sender_id;
    frame[6] = (uint8_t)payload_len;
    rgb_put_u32(frame + 7, sequence);
    rgb_put_u64(frame + 11, timestamp_us);
    len = RGB_HEADER_BYTES + (size_t)payload_len;
    rgb_put_u32(frame + len, rgb_crc32(RGB_SCHEMA_CRC_SEED, frame, len));
    len += RGB_CRC_BYTES;
    if (codec->has_key) {
        rgb_hmac_finish(inner, outer, frame, len, mac);
        memcpy(frame + len, mac, RGB_TAG_BYTES);
        len += RGB_TAG_BYTES;
    }
    if (len > out_cap)
        return RGB_ERR_ARGUMENT;
    memcpy(out, frame, len);
    *out_len = len;
    return RGB_OK;
}

int rgb_encode(rgb_codec_t *codec, const rgb_message_t *m, uint64_t timestamp_us, uint8_t *out,
               size_t out_cap, size_t *out_len)
{
    int status;
    if (codec == NULL)
        return RGB_ERR_ARGUMENT;
    status = rgb_encode_frame(codec, m, codec->next_sequence, timestamp_us, out, out_cap, out_len);
    if (status == RGB_OK)
        codec->next_sequence++; /* unsigned: wraps at 2^32 like the receiver's window */
    return status;
}

/* Constant time, so the tag check does not tell how many leading bytes were right. */
static int rgb_equal(const uint8_t *a, const uint8_t *b, size_t len)
{
    uint8_t diff = 0;
    size_t i;
    for (i = 0; i < len; i++)
        diff |= (uint8_t)(a[i] ^ b[i]);
    return diff == 0;
}

int rgb_decode_frame(const rgb_codec_t *codec, const uint8_t *data, size_t len,
                     rgb_header_t *header, rgb_message_t *m)
{
    size_t expected, crc_end;
    int size, status;
    uint8_t mac[32];
    const rgb_sha256_t *inner, *outer;
    if (codec == NULL || header == NULL || m == NULL || (data == NULL && len > 0))
        return RGB_ERR_ARGUMENT;
    if (len < RGB_MIN_FRAME_BYTES)
        return RGB_REJECT_TOO_SHORT;
    if (len > RGB_MAX_FRAME_BYTES)
        return RGB_REJECT_TOO_LONG;
    header->version = data[2];
    header->flags = data[3];
    header->msg_id = data[4];
    header->sender_id = data[5];
    header->payload_len = data[6];
    header->sequence = rgb_get_u32(data + 7);
    header->timestamp_us = rgb_get_u64(data + 11);
    if (data[0] != RGB_MAGIC_0 || data[1] != RGB_MAGIC_1)
        return RGB_REJECT_BAD_MAGIC;
    if (header->version != RGB_PROTOCOL_VERSION)
        return RGB_REJECT_BAD_VERSION;
    if (header->flags & (uint8_t)~RGB_KNOWN_FLAGS)
        return RGB_REJECT_BAD_FLAGS;
    if (header->payload_len > RGB_MAX_PAYLOAD_BYTES)
        return RGB_REJECT_TOO_LONG;
    crc_end = RGB_HEADER_BYTES + (size_t)header->payload_len;
    expected = crc_end + RGB_CRC_BYTES + ((header->flags & RGB_FLAG_SIGNED) ? RGB_TAG_BYTES : 0u);
    if (len != expected)
        return RGB_REJECT_LENGTH_MISMATCH;
    if (rgb_crc32(RGB_SCHEMA_CRC_SEED, data, crc_end) != rgb_get_u32(data + crc_end))
        return RGB_REJECT_CRC_MISMATCH;
    size = rgb_payload_size(header->msg_id);
    if (size < 0)
        return RGB_REJECT_UNKNOWN_MESSAGE;
    if ((size_t)size != header->payload_len)
        return RGB_REJECT_LENGTH_MISMATCH;
    if (codec->has_key) {
        if (!(header->flags & RGB_FLAG_SIGNED))
            return RGB_REJECT_UNSIGNED;
        rgb_pads_for(codec, header->msg_id, &inner, &outer);
        if (inner == NULL)
            return RGB_REJECT_BAD_TAG; /* bound to a boot, and no session yet */
        rgb_hmac_finish(inner, outer, data, crc_end + RGB_CRC_BYTES, mac);
        if (!rgb_equal(mac, data + crc_end + RGB_CRC_BYTES, RGB_TAG_BYTES))
            return RGB_REJECT_BAD_TAG; /* wrong key, another boot's session, or altered */
    } else if (header->flags & RGB_FLAG_SIGNED) {
        return RGB_REJECT_BAD_TAG; /* signed, but this side has no key to check it */
    }
    status = rgb_unpack_payload(header->msg_id, data + RGB_HEADER_BYTES, m);
    return status;
}

static rgb_peer_t *rgb_find_peer(rgb_codec_t *codec, uint8_t sender_id)
{
    size_t i;
    for (i = 0; i < RGB_MAX_PEERS; i++)
        if (codec->peers[i].in_use && codec->peers[i].sender_id == sender_id)
            return &codec->peers[i];
    return NULL;
}

int rgb_decode(rgb_codec_t *codec, const uint8_t *data, size_t len, rgb_header_t *header,
               rgb_message_t *m)
{
    rgb_peer_t *peer;
    int status = rgb_decode_frame(codec, data, len, header, m);
    if (status != RGB_OK)
        return status;
    if (header->sender_id == codec->sender_id)
        return RGB_REJECT_REFLECTED; /* our own (authentic) frame, echoed back */
    peer = rgb_find_peer(codec, header->sender_id);
    if (peer != NULL) {
        uint32_t ahead = header->sequence - peer->last_sequence; /* modulo 2^32 */
        if (ahead == 0u || ahead >= 0x80000000u)
            return RGB_REJECT_REPLAY;
        if (header->timestamp_us < peer->last_timestamp_us)
            return RGB_REJECT_REPLAY;
    } else {
        /* A new sender takes a free place. With none free it is refused: forgetting another
           sender instead would make that sender's recorded frames fresh again. */
        size_t i;
        for (i = 0; i < RGB_MAX_PEERS && codec->peers[i].in_use; i++)
            ;
        if (i == RGB_MAX_PEERS)
            return RGB_REJECT_TOO_MANY_SENDERS;
        peer = &codec->peers[i];
        peer->in_use = 1;
        peer->sender_id = header->sender_id;
    }
    peer->last_sequence = header->sequence;
    peer->last_timestamp_us = header->timestamp_us;
    return RGB_OK;
}

void rgb_reset_peer(rgb_codec_t *codec, uint8_t sender_id)
{
    rgb_peer_t *peer = rgb_find_peer(codec, sender_id);
    if (peer != NULL)
        memset(peer, 0, sizeof *peer);
}
