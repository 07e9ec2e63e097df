"""Numbers of a run frame as CSV text in ``%.10g``, formatted in C.

A run CSV has about 85 columns of 1 ms rows: Python's ``%`` formatting of its million
numbers took most of a matrix run (BENCHMARKS.md). :func:`format_rows` does the same in a
small C++ function: ``std::to_chars`` with ``chars_format::general`` and precision 10,
which the standard defines as printf's ``%.10g`` and which rounds correctly, as Python
does, so the digits are Python's (NaN is written ``nan``, as Python writes it, whatever
its sign bit; glibc's own ``snprintf`` was slower than Python). Two faster paths give the
same text: whole numbers below 1e10 go through the integer conversion, and numbers of
1e-13 <= |v| < 1e10 are scaled to ten digits exactly (``hi + lo`` with an ``fma``, 10^k an
exact double) and rounded by their fraction; only near a rounding tie or a decade's edge,
and outside that range, ``std::to_chars`` decides (tests/sim/test_csvformat.py compares
with Python's ``format(x, ".10g")``, also at ties, decade edges and their neighbours). It
is compiled once with
the machine's C++ compiler (``$CXX``, g++, c++) into the engine's compile cache
(:func:`pvtool.codegen.compile.compile_library`) and called through ctypes, which releases
the GIL. Without a C++ compiler, or when the library cannot be built,
:func:`format_rows` returns None and the caller formats in Python.
"""

from __future__ import annotations

import ctypes
import os
import shutil
from pathlib import Path

import numpy as np

from pvtool.codegen.compile import compile_library

#: Longest text of one number in ``%.10g`` ("-1.234567891e-308") plus its separator.
MAX_FIELD = 24
#: Rows formatted per call (bounds the buffer: rows x columns x MAX_FIELD bytes).
BLOCK_ROWS = 2048

SOURCE = r"""
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>

/* %.10g of a double v with 1e-13 <= |v| < 1e10, the range where 10^(9 - X) is an exact
   double (X the decimal exponent): m = |v| 10^(9 - X) is formed exactly as hi + lo
   (lo = fma(|v|, 10^k, -hi)), so its rounding to ten digits is decided exactly, except
   within 1e-9 of a tie or at a decade's edge. Returns the end of the text, or nullptr
   where it does not decide (the caller then uses std::to_chars). */
static const double PV_P10[23] = {1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10,
                                  1e11, 1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19,
                                  1e20, 1e21, 1e22};

static char* pv_g10_fast(double v, char* p) {
  double a = std::fabs(v);
  if (!(a >= 1e-13 && a < 1e10)) return nullptr;
  uint64_t bits;
  std::memcpy(&bits, &a, 8);
  int e2 = (int)((bits >> 52) & 0x7ff) - 1023;  /* a = 1.f 2^e2 */
  int X = (e2 * 1233) >> 12;                     /* floor(e2 log10 2): X or X - 1 */
  double hi = 0.0, lo = 0.0;
  for (int tries = 0;; ++tries) {
    int k = 9 - X;
    if (tries == 3 || k < 0 || k > 22) return nullptr;
    hi = a * PV_P10[k];
    lo = std::fma(a, PV_P10[k], -hi);            /* a 10^k = hi + lo exactly */
    if (hi < 1e9) { --X; continue; }
    if (hi >= 1e10) { ++X; continue; }
    break;
  }
  if (hi < 1e9 + 1.0 || hi > 1e10 - 2.0) return nullptr;  /* a decade's edge */
  double fl = std::floor(hi);
  double f = (hi - fl) + lo;                     /* fraction of m, to about 1e-16 */
  if (std::fabs(f - 0.5) < 1e-9) return nullptr; /* a tie, or too near one */
  uint64_t q = (uint64_t)fl;
  if (f > 0.5) ++q;
  char d[10];
  uint32_t h5 = (uint32_t)(q / 100000), l5 = (uint32_t)(q % 100000);
  for (int i = 9; i >= 5; --i) { d[i] = (char)('0' + l5 % 10); l5 /= 10; }
  for (int i = 4; i >= 0; --i) { d[i] = (char)('0' + h5 % 10); h5 /= 10; }
  int n = 10;
  while (n > 1 && d[n - 1] == '0') --n;
  if (v < 0) *p++ = '-';
  if (X >= -4) {  /* fixed: X < 10 here */
    if (X >= 0) {
      for (int i = 0; i <= X; ++i) *p++ = i < n ? d[i] : '0';
      if (n > X + 1) { *p++ = '.'; for (int i = X + 1; i < n; ++i) *p++ = d[i]; }
    } else {
      *p++ = '0'; *p++ = '.';
      for (int i = 0; i < -X - 1; ++i) *p++ = '0';
      for (int i = 0; i < n; ++i) *p++ = d[i];
    }
  } else {
    *p++ = d[0];
    if (n > 1) { *p++ = '.'; for (int i = 1; i < n; ++i) *p++ = d[i]; }
    *p++ = 'e'; *p++ = '-';
    *p++ = (char)('0' + (-X) / 10);
    *p++ = (char)('0' + (-X) % 10);
  }
  return p;
}

/* Rows of a column-major block (ld: leading dimension) as "%.10g" text, fields joined
   by ',' and rows ended by '\n', row i with the bytes suffix[soff[i]:soff[i + 1]]
   before its '\n' when `suffix` is given; returns the number of bytes written, -1 when
   `cap` would be exceeded. Whole numbers below 1e10 in magnitude, which %.10g writes
   as integers (a third to a half of a run's numbers: closed valves, modes, flags), go
   through the integer conversion. */
extern "C" long pv_csv_rows(const double* x, long n_rows, long n_cols, long ld,
                            char* out, long cap, const char* suffix, const long* soff) {
  long pos = 0;
  for (long i = 0; i < n_rows; ++i) {
    for (long j = 0; j < n_cols; ++j) {
      double v = x[i + j * ld];
      if (cap - pos < 32) return -1;
      if (v != v) {
        std::memcpy(out + pos, "nan", 3);
        pos += 3;
      } else if (std::fabs(v) < 1e10 && v == (double)(long long)v) {
        if (v == 0.0 && std::signbit(v)) out[pos++] = '-';
        pos = std::to_chars(out + pos, out + pos + 31, (long long)v).ptr - out;
      } else {
        char* end = pv_g10_fast(v, out + pos);
        pos = (end ? end : std::to_chars(out + pos, out + pos + 31, v,
                                         std::chars_format::general, 10).ptr) - out;
      }
      if (j + 1 < n_cols) out[pos++] = ',';
    }
    if (suffix) {
      long len = soff[i + 1] - soff[i];
      if (cap - pos < len + 1) return -1;
      std::memcpy(out + pos, suffix + soff[i], len);
      pos += len;
    }
    out[pos++] = '\n';
  }
  return pos;
}
"""

#: The loaded library of this process (None: not tried yet; False: not available).
_LIB: ctypes.CDLL | bool | None = None


def _load(path: Path) -> ctypes.CDLL:
    lib = ctypes.CDLL(str(path))
    fn = lib.pv_csv_rows
    fn.restype = ctypes.c_long
    fn.argtypes = [ctypes.c_void_p, ctypes.c_long, ctypes.c_long, ctypes.c_long,
                   ctypes.c_char_p, ctypes.c_long, ctypes.c_char_p, ctypes.c_void_p]
    return lib


def find_cxx() -> str | None:
    """Path of the C++ compiler (``$CXX``, g++, c++) or None."""
    for cand in (os.environ.get("CXX"), "g++", "c++"):
        if cand and shutil.which(cand):
            return shutil.which(cand)
    return None


def _library() -> ctypes.CDLL | None:
    global _LIB
    if _LIB is None:
        cxx = find_cxx()
        lib = None
        if cxx is not None:
            lib, _ = compile_library("pv_csv", SOURCE, cxx, _load,
                                     fallback="writing CSV numbers in Python", suffix=".cpp")
        _LIB = lib if lib is not None else False
    return _LIB or None


def format_rows(values: np.ndarray, suffixes: list[bytes] | None = None
                ) -> list[bytes] | None:
    """The rows of the float array ``values`` (rows x columns) as CSV text in ``%.10g``,
    in blocks of :data:`BLOCK_ROWS` rows (each ends with a newline), row i with
    ``suffixes[i]`` before its newline when given (the text of the columns after the
    numbers, with its leading comma); None when the C formatter is not available."""
    lib = _library()
    if lib is None:
        return None
    a = np.asfortranarray(values, dtype=np.float64)
    n_rows, n_cols = a.shape
    if n_cols == 0:
        return None
    suffix, soff = None, None
    if suffixes is not None:
        if len(suffixes) != n_rows:
            raise ValueError(f"{len(suffixes)} suffixes for {n_rows} rows")
        suffix = b"".join(suffixes)
        soff = np.zeros(n_rows + 1, dtype=np.int64)
        np.cumsum([len(s) for s in suffixes], out=soff[1:])
    # room for every field at its longest, and the 32 bytes the C loop asks before each
    cap = min(BLOCK_ROWS, max(n_rows, 1)) * n_cols * MAX_FIELD + 32
    if soff is not None and n_rows:
        cap += int(np.max(soff[min(BLOCK_ROWS, n_rows):] - soff[:-min(BLOCK_ROWS, n_rows)]))
    buf = ctypes.create_string_buffer(cap)
    blocks = []
    for start in range(0, n_rows, BLOCK_ROWS):
        rows = min(BLOCK_ROWS, n_rows - start)
        ptr = a.ctypes.data + start * a.itemsize
        sp = None if soff is None else soff.ctypes.data + start * soff.itemsize
        n = lib.pv_csv_rows(ptr, rows, n_cols, n_rows, buf, cap, suffix, sp)
        if n < 0:
            raise RuntimeError("CSV formatter: buffer too small")
        blocks.append(buf.raw[:n])
    return blocks
