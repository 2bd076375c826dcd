"""Anti-alias decimation of the step-by-step output: a linear-phase FIR low-pass, chunk by chunk.

Output row ``r`` (time ``t0 + r N dt``, ``N = output_every``) is the centred FIR average

    y_r = sum_m h_m x[r N + (L - 1)/2 - m],   m = 0 .. L - 1,

of the step values ``x[i]`` (zero phase: no delay). Before step 0 and after the last step the
record is extended by its point reflection through the end value (``x[-k] = 2 x[0] - x[k]``), which
continues value and slope and so adds no step to the spectrum. The taps ``h`` (odd length ``L``)
are a Kaiser-window design (:func:`scipy.signal.firwin`, length and shape from
:func:`scipy.signal.kaiserord`) with the pass band up to ``0.4 f_out`` and the stop band from
``0.6 f_out`` (``f_out = 1/(N dt)``), ``ATTENUATION_DB`` deep, cut-off (-6 dB) at ``0.5 f_out``:
content above ``0.6 f_out``, which thinning would fold into ``[0, 0.4 f_out]``, is removed before
thinning, so spectra of the output are right up to ``0.4 f_out``. The chunks overlap by
``L - 1`` steps, so the result does not depend on the chunking.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ATTENUATION_DB = 120.0
PASS_FRACTION = 0.4
"""Pass-band edge as a fraction of the output rate; the stop band starts at ``1 - PASS_FRACTION``."""


@dataclass(frozen=True)
class FirDesign:
    """Taps and the numbers stated in the output's attributes."""

    taps: np.ndarray
    factor: int

    @property
    def polyphase(self) -> np.ndarray:
        """``H (N, Q + 1)``, ``H[p, q] = h'[q N + p]`` with ``h'`` the reversed taps, zero-padded."""
        N = self.factor
        Q = (len(self.taps) - 1) // N
        pad = np.zeros((Q + 1) * N)
        pad[: len(self.taps)] = self.taps[::-1]
        return np.ascontiguousarray(pad.reshape(Q + 1, N).T)

    @property
    def half(self) -> int:
        return (len(self.taps) - 1) // 2

    def describe(self, dt: float) -> dict[str, object]:
        """Attributes for the dataset (Hz from the step ``dt``)."""
        f_out = 1.0 / (self.factor * dt)
        return {"output_filter": f"FIR low-pass, Kaiser window, {len(self.taps)} taps, "
                                 f"{ATTENUATION_DB:g} dB stop band, zero phase, applied before thinning",
                "output_cutoff_hz": 0.5 * f_out, "output_passband_hz": PASS_FRACTION * f_out,
                "output_stopband_hz": (1.0 - PASS_FRACTION) * f_out}


def design(factor: int) -> FirDesign:
    """The anti-alias filter for keeping every ``factor``-th step (``factor >= 2``)."""
    from scipy.signal import firwin, kaiserord

    width = (1.0 - 2.0 * PASS_FRACTION) / factor  # transition 0.4 .. 0.6 f_out, Nyquist units
    numtaps, beta = kaiserord(ATTENUATION_DB, width)
    step = factor if factor % 2 == 0 else 2 * factor  # L - 1 a multiple of the factor, and even
    numtaps = -(-(numtaps - 1) // step) * step + 1  # odd: an integer delay, removed by centring
    taps = firwin(numtaps, 1.0 / factor, window=("kaiser", beta))
    return FirDesign(taps=np.ascontiguousarray(taps), factor=factor)


class FirDecimator:
    """Filters and thins one system's step values, fed in order, block by block.

    ``push(rows)`` takes the step values of the next steps (first call: from step 0) and writes
    every output row whose filter window is complete into ``out[r]``; ``finish()`` writes the
    rest with the end held.
    """

    def __init__(self, fir: FirDesign, n_steps: int, out: np.ndarray):
        self.fir = fir
        self.n_steps = n_steps
        self.out = out
        self.buf: np.ndarray | None = None  # steps buf_start .. buf_start + len(buf) - 1
        self._head: np.ndarray | None = None  # the first steps, until the start extension can be made
        self.buf_start = -fir.half
        self.next_row = 0

    def push(self, rows: np.ndarray) -> None:
        rows = np.asarray(rows)
        if self.buf is None:
            self._head = rows.copy() if self._head is None else np.concatenate([self._head, rows])
            if len(self._head) <= self.fir.half:
                return
            self.buf = np.concatenate([self._extension(self._head, start=True), self._head])
            self._head = None
        else:
            self.buf = np.concatenate([self.buf, rows])
        self._emit(final=False)

    def finish(self) -> None:
        if self.buf is None and self._head is not None:  # a record shorter than half
            self.buf = np.concatenate([self._extension(self._head, start=True), self._head])
        if self.buf is not None:
            self.buf = np.concatenate([self.buf, self._extension(self.buf, start=False)])
            self._emit(final=True)

    def _extension(self, x: np.ndarray, *, start: bool) -> np.ndarray:
        """``half`` steps before the start or after the end: the record reflected through its end
        point (value and slope continue); held where the record is shorter."""
        h = self.fir.half
        if len(x) <= h:
            return np.repeat(x[:1] if start else x[-1:], h, axis=0)
        if start:
            return 2.0 * x[0] - x[h:0:-1]
        return 2.0 * x[-1] - x[-2 : -h - 2 : -1]

    def _rows(self, r0: int, r1: int) -> np.ndarray:
        """Rows ``r0 .. r1 - 1`` by the polyphase form: with ``L - 1 = Q N``, the window of row r
        is the blocks ``r .. r + Q`` of N steps, so ``y_r = sum_q P[r + q, :, q]`` with
        ``P = blocks @ H`` (one matrix product, ``H[p, q] = h'[q N + p]``, ``h'`` the reversed taps)."""
        N, half = self.fir.factor, self.fir.half
        Q = 2 * half // N
        nr = r1 - r0
        off = r0 * N - half - self.buf_start
        seg = self.buf[off : off + (nr + Q) * N]
        if len(seg) < (nr + Q) * N:
            seg = np.concatenate([seg, np.zeros(((nr + Q) * N - len(seg), seg.shape[1]))])
        P = seg.reshape(nr + Q, N, -1).transpose(0, 2, 1) @ self.fir.polyphase  # (nr + Q, n, Q + 1)
        y = P[:nr, :, 0].copy()
        for q in range(1, Q + 1):
            y += P[q : q + nr, :, q]
        return y

    def _emit(self, final: bool) -> None:
        N, half = self.fir.factor, self.fir.half
        end = self.buf_start + len(self.buf)  # first step not in the buffer
        n_out = self.out.shape[0]
        last = (end - 1 - half) // N  # last row whose window ends inside the buffer
        last = min(last, n_out - 1)
        if last >= self.next_row:
            self.out[self.next_row : last + 1] = self._rows(self.next_row, last + 1)
            self.next_row = last + 1
        if not final:  # keep what the next rows' windows need
            drop = self.next_row * N - half - self.buf_start
            if drop > 0:
                self.buf = self.buf[drop:]
                self.buf_start += drop
