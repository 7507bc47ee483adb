"""Writer and reader of eadreg's flat binary weights file (".eadw").

The format is specified in docs/weights-format.md; the C++ side is
include/eadreg/nn/weights_file.hpp. For the same model (same entries and
tensors, inserted in the same order) this writer produces byte-for-byte the
same file as the C++ writer: entries and tensors are written in insertion
order, the data region starts at the first 64-byte boundary after the tensor
table, each tensor starts at the next 64-byte boundary, padding is zero, and
a CRC-32 of everything before it ends the file.

numpy only, so that /usr/bin/python3 can export a model without torch.

    from eadreg_train.weights import WeightsFile
    w = WeightsFile()
    w.set_int_list("levels", [256, 512, 1024])
    w.set_float("ddim_eta", 0.0)
    w.add_tensor("coarse.trunk.0.weight", W)   # out x in, float32
    w.save("model.eadw")
"""

import math
import struct
import zlib

import numpy as np

MAGIC = b"EADREGW\x00"
VERSION = 2  # 2 adds the learned backbone's `backbone.*` tensors; files without them stay version 1
MIN_VERSION = 1
BACKBONE_PREFIX = "backbone."
ENDIAN_MARK = 0x01020304
PREAMBLE_SIZE = 24
CHECKSUM_SIZE = 4
MIN_FILE_SIZE = PREAMBLE_SIZE + 4 + 4 + CHECKSUM_SIZE
ALIGNMENT = 64
MAX_NAME_LENGTH = 255
MAX_STRING_LENGTH = 4096
MAX_LIST_LENGTH = 65536
MAX_RANK = 8

INT64, FLOAT64, STRING, INT64_LIST = 1, 2, 3, 4
TYPE_NAMES = {INT64: "int64", FLOAT64: "float64", STRING: "string", INT64_LIST: "int64-list"}
DTYPE_FLOAT32 = 1

# Keys the pipeline reads, with their fixed types (same table as the C++
# weights_format::reserved_keys).
RESERVED_KEYS = {
    "levels": INT64_LIST,
    "coarse_k": INT64,
    "fine_k": INT64,
    "gmm_components": INT64,
    "bgmm_top_k": INT64,
    "sampling_steps": INT64,
    "training_steps": INT64,
    "noise_schedule": STRING,
    "ddim_eta": FLOAT64,
    "time_embedding_dim": INT64,
    "descriptor_type": STRING,
    "descriptor_dim": INT64,
    "feature_layout_version": INT64,
    "voxel_size": FLOAT64,
    "point_count": INT64,
}


class FormatError(ValueError):
    """A weights file whose contents are malformed."""


def _valid_name(name):
    return isinstance(name, str) and 1 <= len(name) <= MAX_NAME_LENGTH and all(0x20 < ord(c) < 0x7F for c in name)


def _align_up(n):
    return (n + ALIGNMENT - 1) // ALIGNMENT * ALIGNMENT


def _is_int(v):
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))


class WeightsFile:
    """Hyper-parameters and float32 tensors, both kept in insertion order."""

    def __init__(self, name="<in-memory weights>"):
        self.name = name
        self.hyper = {}    # key -> (type tag, value)
        self.tensors = {}  # name -> C-contiguous float32 ndarray

    # ---- hyper-parameters -------------------------------------------------
    def _set(self, key, tag, value):
        if not _valid_name(key):
            raise ValueError(f"hyper-parameter key {key!r} must be 1-255 printable ASCII characters without spaces")
        reserved = RESERVED_KEYS.get(key)
        if reserved is not None and reserved != tag:
            raise ValueError(f"reserved hyper-parameter {key!r} must be {TYPE_NAMES[reserved]}, not {TYPE_NAMES[tag]}")
        self.hyper[key] = (tag, value)  # an existing key keeps its position

    def set_int(self, key, value):
        if not _is_int(value) or not -(2**63) <= int(value) < 2**63:
            raise ValueError(f"hyper-parameter {key!r}: expected an int64, got {value!r}")
        self._set(key, INT64, int(value))

    def set_float(self, key, value):
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f"hyper-parameter {key!r} is NaN or Inf")
        self._set(key, FLOAT64, value)

    def set_string(self, key, value):
        data = value.encode("utf-8")
        if len(data) > MAX_STRING_LENGTH or b"\x00" in data:
            raise ValueError(f"string hyper-parameter {key!r} must be at most {MAX_STRING_LENGTH} bytes without NUL")
        self._set(key, STRING, value)

    def set_int_list(self, key, values):
        values = list(values)
        if len(values) > MAX_LIST_LENGTH or not all(_is_int(v) and -(2**63) <= int(v) < 2**63 for v in values):
            raise ValueError(f"hyper-parameter {key!r}: expected at most {MAX_LIST_LENGTH} int64 values")
        self._set(key, INT64_LIST, [int(v) for v in values])

    def get(self, key, tag=None):
        if key not in self.hyper:
            raise KeyError(f"{self.name}: no hyper-parameter {key!r}")
        found, value = self.hyper[key]
        if tag is not None and found != tag:
            raise TypeError(f"{self.name}: hyper-parameter {key!r} is {TYPE_NAMES[found]}, expected {TYPE_NAMES[tag]}")
        return value

    # ---- tensors ------------------------------------------------------------
    def add_tensor(self, name, array):
        """Adds a float32 tensor (a layer weight is out x in); values are
        stored row-major (C order)."""
        if not _valid_name(name):
            raise ValueError(f"tensor name {name!r} must be 1-255 printable ASCII characters without spaces")
        if name in self.tensors:
            raise ValueError(f"duplicate tensor name {name!r}")
        array = np.ascontiguousarray(np.asarray(array, dtype=np.float32))
        if not 1 <= array.ndim <= MAX_RANK or array.size == 0:
            raise ValueError(f"tensor {name!r}: rank must be 1-{MAX_RANK} and every dimension >= 1, got shape {array.shape}")
        if not np.isfinite(array).all():
            raise ValueError(f"tensor {name!r} has NaN or Inf values")
        self.tensors[name] = array

    # ---- bytes ----------------------------------------------------------------
    def required_version(self):
        """2 when a tensor is under `backbone.`, else 1 (as the C++ writer)."""
        return 2 if any(n.startswith(BACKBONE_PREFIX) for n in self.tensors) else 1

    def serialize(self):
        out = bytearray()
        out += MAGIC
        out += struct.pack("<IIQ", self.required_version(), ENDIAN_MARK, 0)  # file size patched below
        out += struct.pack("<I", len(self.hyper))
        for key, (tag, value) in self.hyper.items():
            out += struct.pack("<I", len(key)) + key.encode("ascii") + struct.pack("<B", tag)
            if tag == INT64:
                out += struct.pack("<q", value)
            elif tag == FLOAT64:
                out += struct.pack("<d", value)
            elif tag == STRING:
                data = value.encode("utf-8")
                out += struct.pack("<I", len(data)) + data
            else:
                out += struct.pack("<I", len(value)) + b"".join(struct.pack("<q", v) for v in value)
        out += struct.pack("<I", len(self.tensors))
        table_end = len(out) + sum(4 + len(n) + 2 + 8 * a.ndim + 16 for n, a in self.tensors.items())
        offsets, cursor = [], table_end
        for array in self.tensors.values():
            cursor = _align_up(cursor)
            offsets.append(cursor)
            cursor += 4 * array.size
        for (name, array), offset in zip(self.tensors.items(), offsets):
            out += struct.pack("<I", len(name)) + name.encode("ascii") + struct.pack("<BB", DTYPE_FLOAT32, array.ndim)
            out += b"".join(struct.pack("<Q", d) for d in array.shape)
            out += struct.pack("<QQ", offset, 4 * array.size)
        for array in self.tensors.values():
            out += b"\x00" * (_align_up(len(out)) - len(out))
            out += array.astype("<f4", copy=False).tobytes(order="C")
        struct.pack_into("<Q", out, 16, len(out) + CHECKSUM_SIZE)
        out += struct.pack("<I", zlib.crc32(bytes(out)) & 0xFFFFFFFF)
        return bytes(out)

    def save(self, path):
        with open(path, "wb") as f:
            f.write(self.serialize())

    @staticmethod
    def load(path):
        with open(path, "rb") as f:
            return WeightsFile.parse(f.read(), path)

    @staticmethod
    def parse(data, name="<bytes>"):
        """Validates and decodes a file; FormatError naming the field on any fault."""

        def fail(field, expected, found):
            raise FormatError(f"{name}: {field}: expected {expected}, found {found}")

        size = len(data)
        if size < len(MAGIC):
            fail("file size", f"at least {MIN_FILE_SIZE} bytes (file too short)", f"{size} bytes")
        if data[:8] != MAGIC:
            fail("magic", repr(MAGIC), repr(bytes(data[:8])))
        if size < MIN_FILE_SIZE:
            fail("file size", f"at least {MIN_FILE_SIZE} bytes (file too short)", f"{size} bytes")
        version, mark, declared = struct.unpack_from("<IIQ", data, 8)
        if not MIN_VERSION <= version <= VERSION:
            fail("format version", f"{MIN_VERSION} to {VERSION}", str(version))
        if mark != ENDIAN_MARK:
            fail("endianness mark", "bytes 04 03 02 01", data[12:16].hex(" "))
        if declared != size:
            fail("file size", f"{declared} bytes as declared in the header", f"{size} bytes")
        end = size - CHECKSUM_SIZE
        pos = PREAMBLE_SIZE

        def take(n, field):
            nonlocal pos
            if end - pos < n:
                fail(field, f"{n} more header bytes at offset {pos}", f"only {end - pos} (truncated header)")
            chunk = data[pos:pos + n]
            pos += n
            return chunk

        def u(fmt, field):
            return struct.unpack(fmt, take(struct.calcsize(fmt), field))[0]

        def read_name(where):
            length = u("<I", where + " name length")
            if not 1 <= length <= MAX_NAME_LENGTH:
                fail(where + " name length", f"1 to {MAX_NAME_LENGTH} bytes", str(length))
            raw = take(length, where + " name")
            if not all(0x20 < b < 0x7F for b in raw):
                fail(where + " name", "printable ASCII without spaces", "a control, space or non-ASCII byte")
            return raw.decode("ascii")

        model = WeightsFile(name)
        count = u("<I", "hyper-parameter count")
        if count > (end - pos) // 10:
            fail("hyper-parameter count", f"at most {(end - pos) // 10}", str(count))
        for e in range(count):
            key = read_name(f"hyper-parameter {e}")
            field = f"hyper-parameter {e} '{key}'"
            if key in model.hyper:
                fail(field + " name", "a unique key", "a duplicate of an earlier entry")
            tag = u("<B", field + " type")
            if tag not in TYPE_NAMES:
                fail(field + " type", "1 (int64), 2 (float64), 3 (string) or 4 (int64-list)", f"tag {tag}")
            if key in RESERVED_KEYS and RESERVED_KEYS[key] != tag:
                fail(field + " type", f"{TYPE_NAMES[RESERVED_KEYS[key]]} (a reserved key)", TYPE_NAMES[tag])
            if tag == INT64:
                value = u("<q", field + " value")
            elif tag == FLOAT64:
                value = u("<d", field + " value")
                if not math.isfinite(value):
                    fail(field + " value", "a finite float64", str(value))
            elif tag == STRING:
                length = u("<I", field + " string length")
                if length > min(MAX_STRING_LENGTH, end - pos):
                    fail(field + " string length", f"at most {min(MAX_STRING_LENGTH, end - pos)} bytes", str(length))
                raw = take(length, field + " string")
                if b"\x00" in raw:
                    fail(field + " string", "no NUL bytes", "a NUL byte")
                value = raw.decode("utf-8")
            else:
                length = u("<I", field + " list length")
                if length > min(MAX_LIST_LENGTH, (end - pos) // 8):
                    fail(field + " list length", f"at most {min(MAX_LIST_LENGTH, (end - pos) // 8)} elements", str(length))
                value = [u("<q", field + " list element") for _ in range(length)]
            model.hyper[key] = (tag, value)

        count = u("<I", "tensor count")
        if count > (end - pos) // 31:
            fail("tensor count", f"at most {(end - pos) // 31}", str(count))
        records = []
        for i in range(count):
            tname = read_name(f"tensor {i}")
            field = f"tensor {i} '{tname}'"
            if version < 2 and tname.startswith(BACKBONE_PREFIX):
                fail(field + " name", f"no backbone tensor in a format version {version} file",
                     "one (backbone tensors need format version 2)")
            if any(r[0] == tname for r in records):
                fail(field + " name", "a unique tensor name", "a duplicate of an earlier tensor")
            dtype = u("<B", field + " dtype")
            if dtype != DTYPE_FLOAT32:
                fail(field + " dtype", "1 (float32)", f"tag {dtype}")
            rank = u("<B", field + " rank")
            if not 1 <= rank <= MAX_RANK:
                fail(field + " rank", f"1 to {MAX_RANK}", str(rank))
            shape, elements = [], 1
            for d in range(rank):
                dim = u("<Q", f"{field} shape[{d}]")
                if dim == 0:
                    fail(f"{field} shape[{d}]", "a dimension >= 1", "0")
                elements *= dim
                if elements > size // 4:
                    fail(field + " shape", f"at most {size // 4} elements in all", f"a larger shape at dimension {d}")
                shape.append(dim)
            offset = u("<Q", field + " offset")
            nbytes = u("<Q", field + " byte size")
            if nbytes != 4 * elements:
                fail(field + " byte size", str(4 * elements), str(nbytes))
            if offset % ALIGNMENT:
                fail(field + " offset", f"a multiple of {ALIGNMENT}", f"{offset} (not aligned)")
            records.append((tname, shape, offset, nbytes, field))
        for tname, shape, offset, nbytes, field in records:
            if offset < pos:
                fail(field + " offset", f"at least {pos} (the end of the tensor table)", f"{offset} (out of bounds)")
            if offset + nbytes > end:
                fail(field + " offset/byte size", f"data ending by byte {end}", f"offset {offset} + {nbytes} bytes (out of bounds)")
        spans = sorted(records, key=lambda r: r[2])
        for prev, cur in zip(spans, spans[1:]):
            if cur[2] < prev[2] + prev[3]:
                fail(cur[4] + " offset", f"at least {prev[2] + prev[3]}", f"{cur[2]} (overlapping tensors)")
        stored = struct.unpack_from("<I", data, end)[0]
        computed = zlib.crc32(bytes(data[:end])) & 0xFFFFFFFF
        if stored != computed:
            fail("checksum", f"CRC-32 0x{computed:08x}", f"0x{stored:08x} (checksum mismatch)")
        for tname, shape, offset, nbytes, field in records:
            array = np.frombuffer(data, dtype="<f4", count=nbytes // 4, offset=offset).astype(np.float32).reshape(shape)
            if not np.isfinite(array).all():
                fail(field + " values", "finite float32", "NaN or Inf")
            model.tensors[tname] = array
        return model
