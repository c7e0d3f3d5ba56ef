/*
 * native_codec.c - the codec's fast path as a CPython extension (built by native.py, optional).
 *
 * Why: a station sends a setpoint and reads a frame every few milliseconds and sleeps between,
 * so every call runs with cold caches. The pure-Python fast path (fastpath.py) needs about a
 * dozen interpreter-level calls per frame (struct, zlib, two hash copies, updates and digests,
 * slot setters); here each frame is one call. It uses the firmware's own C99 code for CRC-32,
 * SHA-256 and the HMAC pads (c/rgblimp_protocol.c, included below), so the station and the
 * ESP32 share one implementation.
 *
 * It decides nothing the Python codec would decide differently: `encode` and `decode` return
 * None for anything unusual (a value of another type or out of range, a non-finite float, an
 * unknown message, a bad length, CRC or tag, a frame not signed as the key requires, an enum
 * value without a member, a message with arrays to encode), and the caller then runs the
 * general Python path, which produces the same bytes or raises the documented error with its
 * reason. tests/unit/test_protocol_native.py compares both on golden vectors, random messages
 * and mutated frames. The replay window stays in Python (codec.py), under the codec's lock.
 *
 * The message layouts come from Python once (`setup`, from messages.py via fastpath.py): for
 * each message its class, id, payload size and fields (struct code, count, the slot descriptor,
 * the enum type and its value -> member map).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <float.h>
#include <math.h>
#include <string.h>

#include "c/rgblimp_protocol.c"

#define NATIVE_ABI 1 /* native.py checks it: a stale cached build is never used */
#define MAX_FIELDS 32

typedef struct {
    char code;           /* struct code: B b H h I i Q q f */
    int count;           /* 1, or the length of a fixed array (a tuple) */
    int size;            /* bytes per element */
    PyObject *descr;     /* the class's slot descriptor (get and set) */
    PyObject *enum_type; /* exact type an encoded value must have for enum fields, else NULL */
    PyObject *members;   /* enum value -> member (decode), else NULL */
} field_t;

typedef struct {
    PyTypeObject *cls;
    int msg_id;
    int payload_size;
    int nfields;
    int scalar; /* no arrays: encodable here */
    field_t fields[MAX_FIELDS];
} message_t;

static message_t *messages[256]; /* by msg_id; NULL: unknown here */
static message_t *registered[256]; /* the same, in registration order (encode looks up by type) */
static int n_registered;
static PyTypeObject *header_cls, *frame_cls;
static PyObject *header_descr[7]; /* version, msg_id, flags, sender_id, sequence, ts, len */
static PyObject *frame_descr[2];  /* header, message */

/* ---- Key: the HMAC pad states of one 32-byte key, or none (unsigned frames) ---- */

typedef struct {
    PyObject_HEAD int has_key;
    rgb_sha256_t inner, outer;
} KeyObject;

static int Key_init(KeyObject *self, PyObject *args, PyObject *kwds)
{
    PyObject *key;
    static char *names[] = {"key", NULL};
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "O:Key", names, &key))
        return -1;
    self->has_key = 0;
    if (key == Py_None)
        return 0;
    if (!PyBytes_Check(key) || PyBytes_GET_SIZE(key) != RGB_KEY_BYTES) {
        PyErr_Format(PyExc_ValueError, "a protocol key is %d bytes", RGB_KEY_BYTES);
        return -1;
    }
    rgb_hmac_pads((const uint8_t *)PyBytes_AS_STRING(key), RGB_KEY_BYTES, &self->inner,
                  &self->outer);
    self->has_key = 1;
    return 0;
}

static void put_le(uint8_t *out, uint64_t v, int size)
{
    int i;
    for (i = 0; i < size; i++)
        out[i] = (uint8_t)(v >> (8 * i));
}

static uint64_t get_le(const uint8_t *in, int size)
{
    uint64_t v = 0;
    int i;
    for (i = size - 1; i >= 0; i--)
        v = (v << 8) | in[i];
    return v;
}

/* An exact int in [0, max] as uint64, or -1 (no error set) when it is not one. */
static int exact_uint(PyObject *v, uint64_t max, uint64_t *out)
{
    int overflow = 0;
    long long s;
    if (!PyLong_CheckExact(v))
        return -1;
    s = PyLong_AsLongLongAndOverflow(v, &overflow);
    if (overflow > 0) {
        unsigned long long u = PyLong_AsUnsignedLongLong(v);
        if (u == (unsigned long long)-1 && PyErr_Occurred()) {
            PyErr_Clear();
            return -1;
        }
        if (u > max)
            return -1;
        *out = u;
        return 0;
    }
    if (overflow < 0 || s < 0 || (uint64_t)s > max)
        return -1;
    *out = (uint64_t)s;
    return 0;
}

/* One scalar value into `out` (little-endian); 0, or -1 when the general path must decide. */
static int pack_value(const field_t *f, PyObject *v, uint8_t *out)
{
    if (f->enum_type != NULL) {
        if ((PyObject *)Py_TYPE(v) != f->enum_type)
            return -1;
    } else if (f->code == 'f') {
        if (!PyFloat_CheckExact(v))
            return -1;
    } else if (!PyLong_CheckExact(v)) {
        return -1;
    }
    if (f->code == 'f') {
        double d = PyFloat_AS_DOUBLE(v);
        float x;
        uint32_t bits;
        if (!isfinite(d) || fabs(d) > FLT_MAX)
            return -1;
        x = (float)d;
        memcpy(&bits, &x, sizeof bits);
        put_le(out, bits, 4);
        return 0;
    }
    {
        int overflow = 0;
        long long s = PyLong_AsLongLongAndOverflow(v, &overflow);
        uint64_t u;
        if (s == -1 && PyErr_Occurred()) {
            PyErr_Clear();
            return -1;
        }
        switch (f->code) {
        case 'B': if (overflow || s < 0 || s > 0xFF) return -1; break;
        case 'H': if (overflow || s < 0 || s > 0xFFFF) return -1; break;
        case 'I': if (overflow || s < 0 || s > 0xFFFFFFFFLL) return -1; break;
        case 'b': if (overflow || s < -128 || s > 127) return -1; break;
        case 'h': if (overflow || s < -32768 || s > 32767) return -1; break;
        case 'i': if (overflow || s < INT32_MIN || s > INT32_MAX) return -1; break;
        case 'q': if (overflow) return -1; break;
        case 'Q':
            if (exact_uint(v, UINT64_MAX, &u) != 0)
                return -1;
            put_le(out, u, 8);
            return 0;
        default: return -1;
        }
        put_le(out, (uint64_t)s, f->size);
        return 0;
    }
}

/* Key.encode(message, sender_id, sequence, timestamp_us) -> bytes | None */
static PyObject *Key_encode(KeyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    uint8_t frame[RGB_MAX_FRAME_BYTES];
    PyObject *message;
    const message_t *m = NULL;
    uint64_t sender, sequence, ts;
    size_t len, i;
    int j;
    if (nargs != 4) {
        PyErr_SetString(PyExc_TypeError, "encode(message, sender_id, sequence, timestamp_us)");
        return NULL;
    }
    message = args[0];
    for (j = 0; j < n_registered; j++) {
        if (registered[j]->cls == Py_TYPE(message)) {
            m = registered[j];
            break;
        }
    }
    if (m == NULL || !m->scalar || exact_uint(args[1], 0xFF, &sender) != 0
        || exact_uint(args[2], 0xFFFFFFFFu, &sequence) != 0
        || exact_uint(args[3], UINT64_MAX, &ts) != 0)
        Py_RETURN_NONE;
    frame[0] = RGB_MAGIC_0;
    frame[1] = RGB_MAGIC_1;
    frame[2] = RGB_PROTOCOL_VERSION;
    frame[3] = self->has_key ? RGB_FLAG_SIGNED : 0u;
    frame[4] = (uint8_t)m->msg_id;
    frame[5] = (uint8_t)sender;
    frame[6] = (uint8_t)m->payload_size;
    put_le(frame + 7, sequence, 4);
    put_le(frame + 11, ts, 8);
    len = RGB_HEADER_BYTES;
    for (j = 0; j < m->nfields; j++) {
        const field_t *f = &m->fields[j];
        descrgetfunc get = Py_TYPE(f->descr)->tp_descr_get;
        PyObject *v = get(f->descr, message, (PyObject *)m->cls);
        int bad;
        if (v == NULL) {
            PyErr_Clear();
            Py_RETURN_NONE;
        }
        bad = pack_value(f, v, frame + len);
        Py_DECREF(v);
        if (bad)
            Py_RETURN_NONE;
        len += (size_t)f->size;
    }
    put_le(frame + len, rgb_crc32(RGB_SCHEMA_CRC_SEED, frame, len), 4);
    len += RGB_CRC_BYTES;
    if (self->has_key) {
        uint8_t mac[32];
        rgb_hmac_finish(&self->inner, &self->outer, frame, len, mac);
        for (i = 0; i < RGB_TAG_BYTES; i++)
            frame[len + i] = mac[i];
        len += RGB_TAG_BYTES;
    }
    return PyBytes_FromStringAndSize((const char *)frame, (Py_ssize_t)len);
}

/* One element at `in` as a Python object, or NULL with no error set when the general path must
 * decide (a non-finite float, an enum value without a member); NULL with an error: a real one. */
static PyObject *unpack_value(const field_t *f, const uint8_t *in)
{
    uint64_t raw = get_le(in, f->size);
    PyObject *v;
    switch (f->code) {
    case 'f': {
        uint32_t bits = (uint32_t)raw;
        float x;
        memcpy(&x, &bits, sizeof x);
        if (!rgb_f32_is_finite(x))
            return NULL;
        return PyFloat_FromDouble((double)x);
    }
    case 'b': v = PyLong_FromLong((int8_t)raw); break;
    case 'h': v = PyLong_FromLong((int16_t)raw); break;
    case 'i': v = PyLong_FromLong((int32_t)raw); break;
    case 'q': v = PyLong_FromLongLong((int64_t)raw); break;
    default: v = PyLong_FromUnsignedLongLong(raw); break;
    }
    if (v == NULL || f->members == NULL)
        return v;
    {
        PyObject *member = PyDict_GetItemWithError(f->members, v);
        Py_DECREF(v);
        Py_XINCREF(member);
        return member; /* NULL without error: no such member */
    }
}

static int set_slot(PyObject *descr, PyObject *obj, PyObject *value)
{
    int rc = Py_TYPE(descr)->tp_descr_set(descr, obj, value);
    Py_DECREF(value);
    return rc;
}

static PyObject *new_object(PyTypeObject *cls)
{
    static PyObject *empty;
    if (empty == NULL && (empty = PyTuple_New(0)) == NULL)
        return NULL;
    return PyBaseObject_Type.tp_new(cls, empty, NULL); /* object.__new__(cls) */
}

/* Key.decode(data: bytes) -> Frame | None (no replay check: the codec does it) */
static PyObject *Key_decode(KeyObject *self, PyObject *data)
{
    const uint8_t *in;
    const message_t *m;
    Py_ssize_t len;
    size_t body_end, at;
    PyObject *message = NULL, *header = NULL, *frame = NULL;
    int signed_, j, k;
    if (!PyBytes_CheckExact(data))
        Py_RETURN_NONE;
    in = (const uint8_t *)PyBytes_AS_STRING(data);
    len = PyBytes_GET_SIZE(data);
    if (len < RGB_MIN_FRAME_BYTES || in[0] != RGB_MAGIC_0 || in[1] != RGB_MAGIC_1
        || in[2] != RGB_PROTOCOL_VERSION || (in[3] & ~RGB_FLAG_SIGNED) != 0)
        Py_RETURN_NONE;
    m = messages[in[4]];
    signed_ = in[3] & RGB_FLAG_SIGNED;
    if (m == NULL || in[6] != m->payload_size || signed_ != self->has_key)
        Py_RETURN_NONE;
    body_end = RGB_HEADER_BYTES + (size_t)m->payload_size;
    if ((size_t)len != body_end + RGB_CRC_BYTES + (signed_ ? RGB_TAG_BYTES : 0))
        Py_RETURN_NONE;
    if (rgb_crc32(RGB_SCHEMA_CRC_SEED, in, body_end) != (uint32_t)get_le(in + body_end, 4))
        Py_RETURN_NONE;
    if (signed_) {
        uint8_t mac[32];
        rgb_hmac_finish(&self->inner, &self->outer, in, body_end + RGB_CRC_BYTES, mac);
        if (!rgb_equal(mac, in + body_end + RGB_CRC_BYTES, RGB_TAG_BYTES))
            Py_RETURN_NONE;
    }
    if ((message = new_object(m->cls)) == NULL)
        return NULL;
    at = RGB_HEADER_BYTES;
    for (j = 0; j < m->nfields; j++) {
        const field_t *f = &m->fields[j];
        PyObject *value;
        if (f->count == 1) {
            value = unpack_value(f, in + at);
        } else if ((value = PyTuple_New(f->count)) != NULL) {
            for (k = 0; k < f->count; k++) {
                PyObject *item = unpack_value(f, in + at + (size_t)(k * f->size));
                if (item == NULL) {
                    Py_CLEAR(value);
                    break;
                }
                PyTuple_SET_ITEM(value, k, item);
            }
        }
        if (value == NULL)
            goto unusual;
        if (set_slot(f->descr, message, value) != 0)
            goto error;
        at += (size_t)(f->size * f->count);
    }
    if ((header = new_object(header_cls)) == NULL)
        goto error;
    {
        PyObject *values[7];
        values[0] = PyLong_FromLong(in[2]);
        values[1] = PyLong_FromLong(in[4]);
        values[2] = PyLong_FromLong(in[3]);
        values[3] = PyLong_FromLong(in[5]);
        values[4] = PyLong_FromUnsignedLongLong(get_le(in + 7, 4));
        values[5] = PyLong_FromUnsignedLongLong(get_le(in + 11, 8));
        values[6] = PyLong_FromLong(in[6]);
        int failed = 0;
        for (j = 0; j < 7; j++) {
            if (values[j] == NULL || failed) {
                Py_XDECREF(values[j]);
                failed = 1;
            } else if (set_slot(header_descr[j], header, values[j]) != 0) {
                failed = 1;
            }
        }
        if (failed)
            goto error;
    }
    if ((frame = new_object(frame_cls)) == NULL)
        goto error;
    Py_INCREF(header); /* each reference given to set_slot is its own, whatever happens */
    if (set_slot(frame_descr[0], frame, header) != 0)
        goto error;
    Py_INCREF(message);
    if (set_slot(frame_descr[1], frame, message) != 0)
        goto error;
    Py_DECREF(header);
    Py_DECREF(message);
    return frame;
unusual:
    if (PyErr_Occurred())
        goto error;
    Py_DECREF(message);
    Py_RETURN_NONE;
error:
    Py_XDECREF(frame);
    Py_XDECREF(header);
    Py_XDECREF(message);
    return NULL;
}

static PyObject *Key_get_signed(KeyObject *self, void *closure)
{
    (void)closure;
    return PyBool_FromLong(self->has_key);
}

static PyMethodDef Key_methods[] = {
    {"encode", (PyCFunction)(void (*)(void))Key_encode, METH_FASTCALL,
     "encode(message, sender_id, sequence, timestamp_us) -> frame bytes, or None: ask the "
     "general path"},
    {"decode", (PyCFunction)Key_decode, METH_O,
     "decode(data) -> Frame (checked, no replay check), or None: ask the general path"},
    {NULL, NULL, 0, NULL},
};

static PyGetSetDef Key_getset[] = {
    {"signed", (getter)Key_get_signed, NULL, "whether frames are signed and must be", NULL},
    {NULL, NULL, NULL, NULL, NULL},
};

static PyTypeObject KeyType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "firmware_protocol._rgblimp_native.Key",
    .tp_basicsize = sizeof(KeyObject),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Key(key: bytes | None): encode and decode frames signed with `key` (or unsigned)",
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)Key_init,
    .tp_methods = Key_methods,
    .tp_getset = Key_getset,
};

/* ---- setup: the layouts from Python ---- */

static int code_size(char code)
{
    switch (code) {
    case 'B': case 'b': return 1;
    case 'H': case 'h': return 2;
    case 'I': case 'i': case 'f': return 4;
    case 'Q': case 'q': return 8;
    default: return 0;
    }
}

static int take_descriptors(PyObject *seq, PyObject **out, Py_ssize_t n, const char *what)
{
    Py_ssize_t i;
    if (!PyTuple_Check(seq) || PyTuple_GET_SIZE(seq) != n) {
        PyErr_Format(PyExc_ValueError, "%s: %zd slot descriptors expected", what, n);
        return -1;
    }
    for (i = 0; i < n; i++) {
        PyObject *d = PyTuple_GET_ITEM(seq, i);
        if (Py_TYPE(d)->tp_descr_get == NULL || Py_TYPE(d)->tp_descr_set == NULL) {
            PyErr_Format(PyExc_TypeError, "%s: item %zd is not a slot descriptor", what, i);
            return -1;
        }
        Py_INCREF(d);
        out[i] = d;
    }
    return 0;
}

/* setup(header_cls, header_descriptors, frame_cls, frame_descriptors, messages) with messages a
 * tuple of (msg_id, cls, payload_size, fields), fields a tuple of
 * (code, count, descriptor, enum_type | None, members | None). Called once, at import. */
static PyObject *native_setup(PyObject *module, PyObject *args)
{
    PyObject *hcls, *hdescr, *fcls, *fdescr, *specs;
    Py_ssize_t i, j;
    (void)module;
    if (!PyArg_ParseTuple(args, "O!O!O!O!O!:setup", &PyType_Type, &hcls, &PyTuple_Type, &hdescr,
                          &PyType_Type, &fcls, &PyTuple_Type, &fdescr, &PyTuple_Type, &specs))
        return NULL;
    if (header_cls != NULL) {
        PyErr_SetString(PyExc_RuntimeError, "setup was already called");
        return NULL;
    }
    if (take_descriptors(hdescr, header_descr, 7, "Header") != 0
        || take_descriptors(fdescr, frame_descr, 2, "Frame") != 0)
        return NULL;
    Py_INCREF(hcls);
    Py_INCREF(fcls);
    header_cls = (PyTypeObject *)hcls;
    frame_cls = (PyTypeObject *)fcls;
    for (i = 0; i < PyTuple_GET_SIZE(specs); i++) {
        PyObject *cls, *fields;
        int msg_id, size, total = 0;
        message_t *m;
        if (!PyArg_ParseTuple(PyTuple_GET_ITEM(specs, i), "iO!iO!:message", &msg_id,
                              &PyType_Type, &cls, &size, &PyTuple_Type, &fields))
            return NULL;
        if (msg_id < 0 || msg_id > 255 || messages[msg_id] != NULL
            || PyTuple_GET_SIZE(fields) > MAX_FIELDS || size > RGB_MAX_PAYLOAD_BYTES) {
            PyErr_Format(PyExc_ValueError, "message id %d: bad or repeated layout", msg_id);
            return NULL;
        }
        if ((m = PyMem_Calloc(1, sizeof *m)) == NULL)
            return PyErr_NoMemory();
        m->cls = (PyTypeObject *)cls;
        m->msg_id = msg_id;
        m->payload_size = size;
        m->nfields = (int)PyTuple_GET_SIZE(fields);
        m->scalar = 1;
        for (j = 0; j < m->nfields; j++) {
            field_t *f = &m->fields[j];
            const char *code;
            PyObject *descr, *enum_type, *members;
            if (!PyArg_ParseTuple(PyTuple_GET_ITEM(fields, j), "siOOO:field", &code, &f->count,
                                  &descr, &enum_type, &members)) {
                PyMem_Free(m);
                return NULL;
            }
            f->code = code[0];
            f->size = code_size(f->code);
            if (code[1] != '\0' || f->size == 0 || f->count < 1
                || Py_TYPE(descr)->tp_descr_get == NULL || Py_TYPE(descr)->tp_descr_set == NULL
                || (members != Py_None && !PyDict_Check(members))) {
                PyMem_Free(m);
                PyErr_Format(PyExc_ValueError, "message id %d field %zd: bad layout", msg_id, j);
                return NULL;
            }
            total += f->size * f->count;
            m->scalar &= f->count == 1;
            Py_INCREF(descr);
            f->descr = descr;
            if (enum_type != Py_None) {
                Py_INCREF(enum_type);
                f->enum_type = enum_type;
            }
            if (members != Py_None) {
                Py_INCREF(members);
                f->members = members;
            }
        }
        if (total != size) {
            PyMem_Free(m);
            PyErr_Format(PyExc_ValueError, "message id %d: fields make %d bytes, not %d", msg_id,
                         total, size);
            return NULL;
        }
        Py_INCREF(cls);
        messages[msg_id] = m;
        registered[n_registered++] = m;
    }
    Py_RETURN_NONE;
}

/* hmac_sha256(key, data) -> 32 bytes: the firmware's HMAC, for the tests to check it. */
static PyObject *native_hmac(PyObject *module, PyObject *args)
{
    Py_buffer key, data;
    uint8_t mac[32];
    (void)module;
    if (!PyArg_ParseTuple(args, "y*y*:hmac_sha256", &key, &data))
        return NULL;
    rgb_hmac_sha256(key.buf, (size_t)key.len, data.buf, (size_t)data.len, mac);
    PyBuffer_Release(&key);
    PyBuffer_Release(&data);
    return PyBytes_FromStringAndSize((const char *)mac, 32);
}

static PyMethodDef native_methods[] = {
    {"setup", native_setup, METH_VARARGS, "register the message layouts (once)"},
    {"hmac_sha256", native_hmac, METH_VARARGS, "HMAC-SHA256 of data with key (32 bytes)"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef native_module = {
    PyModuleDef_HEAD_INIT, "_rgblimp_native",
    "The codec's fast path in C (see native_codec.c); loaded by firmware_protocol.native.", -1,
    native_methods, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__rgblimp_native(void)
{
    PyObject *m;
    if (PyType_Ready(&KeyType) < 0)
        return NULL;
    if ((m = PyModule_Create(&native_module)) == NULL)
        return NULL;
    Py_INCREF(&KeyType);
    if (PyModule_AddObject(m, "Key", (PyObject *)&KeyType) < 0
        || PyModule_AddIntConstant(m, "ABI", NATIVE_ABI) < 0
        || PyModule_AddIntConstant(m, "SCHEMA_CRC_SEED", (long)RGB_SCHEMA_CRC_SEED) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
