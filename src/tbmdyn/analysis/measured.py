"""One measured record against one machine: identification, pairing, spectra side by side.

:func:`compare_measurement` runs the loop of ``tbmdyn compare``: the record's longest stretch
without gaps or clipping is identified (:func:`tbmdyn.analysis.oma.identify`, harmonics of the
machine's speed set apart), the model's modes at the sensors are paired with the identified ones
(:func:`tbmdyn.analysis.compare.compare_modes`), and the machine is simulated sampled like the
sensors (same channels, quantity and rate) for the spectra overlay.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from tbmdyn.analysis.compare import ModeComparison, compare_modes, harmonics_of, model_modes
from tbmdyn.analysis.observability import Observability, observability
from tbmdyn.analysis.oma import Identification, OMASettings, identify
from tbmdyn.errors import InputError
from tbmdyn.measurement.records import Record, check_band
from tbmdyn.measurement.sensors import SensorSet
from tbmdyn.model.tbm import TBMModel

__all__ = ["MeasuredComparison", "compare_measurement"]


@dataclass(frozen=True)
class MeasuredComparison:
    """What :func:`compare_measurement` found: the identification, the pairing, the spectra
    (:func:`compare_measurement` has a worked example on a simulated record).

    Examples
    --------
    >>> import dataclasses
    >>> from tbmdyn.analysis.measured import MeasuredComparison
    >>> [f.name for f in dataclasses.fields(MeasuredComparison)]
    ['record', 'identification', 'comparison', 'spectra', 'simulated_spectra', 'segment', 'observability']
    """

    record: Record
    identification: Identification
    comparison: ModeComparison
    spectra: pd.DataFrame
    """Welch PSD of each motion channel (SI units squared per Hz), index frequency in Hz."""
    simulated_spectra: pd.DataFrame | None
    segment: slice
    observability: Observability | None = None
    """The Cramér-Rao rule behind ``not observable`` (None: the shape-amplitude rule was used)."""

    def units(self) -> list[str]:
        """The SI unit of each motion channel, in column order."""
        return [s.si_unit for s in self.record.sensors.motion_sensors]


def _psd(values: np.ndarray, fs: float, channels: tuple[str, ...], band: tuple[float, float]) -> pd.DataFrame:
    from scipy import signal

    f, p = signal.welch(values - values.mean(axis=0), fs, nperseg=min(len(values), round(8 * fs)), axis=0)
    keep = (f >= band[0]) & (f <= band[1])
    return pd.DataFrame(p[keep], index=pd.Index(f[keep], name="frequency_hz"), columns=list(channels))


def compare_measurement(tbm: TBMModel, record: Record, *, band_hz: tuple[float, float] = (2.0, 100.0),
                        settings: OMASettings | None = None, simulate_seconds: float = 0.0, seed: int = 1,
                        frequency_window: float = 0.15, noise: float | None = 0.05,
                        load_seconds: float = 120.0) -> MeasuredComparison:
    """Identify ``record``'s modes and put them beside ``tbm``'s at the sensors.

    Parameters
    ----------
    tbm : TBMModel
        The machine (:func:`tbmdyn.api.build`).
    record : Record
        The measurement (:func:`tbmdyn.measurement.read_record`).
    band_hz : (float, float)
        The band identified and shown, Hz; the record's rate must be at least 2.5 times its top.
    settings : OMASettings, optional
        Identification settings (their band is replaced by ``band_hz``).
    simulate_seconds : float
        Length of the simulation sampled like the sensors for the spectra overlay (0: none).
    seed : int
        Seed of the simulation's loads.
    frequency_window : float
        Largest relative frequency difference of a pair (the model may be off before updating).
    noise : float or None
        The sensors' noise as a fraction of each channel's RMS, for the Cramér-Rao rule of
        ``not observable`` (:func:`tbmdyn.analysis.observability.observability`, on the model and
        the record's length, rate and channel RMS); None: the shape-amplitude rule instead.
    load_seconds : float
        Seconds of the load model behind the rule's load spectrum.

    Returns
    -------
    MeasuredComparison
        The identification, the pairing with the model's modes (``comparison.to_pandas()``) and
        the spectra.

    Examples
    --------
    Three axial accelerometers on the cutterhead of the simulated machine, 12 s at 1 kHz (a coarse
    step, so that the example is quick: the run's axial mode lies 1.5 % below the model's 69.2 Hz,
    the trapezoidal rule's period elongation, :func:`~tbmdyn.analysis.synthetic.newmark_frequency`):

    >>> import tbmdyn
    >>> from tbmdyn.measurement.sensors import sensors_from_dict
    >>> from tbmdyn.analysis.synthetic import newmark_frequency, simulated_record
    >>> tbm = tbmdyn.build(tbmdyn.load_machine())
    >>> s = sensors_from_dict({"sensor": [{"channel": c, "quantity": "acceleration", "unit": "m/s^2", "dof": d}
    ...                                   for c, d in (("Z", "center.z"), ("S1", "split1.z"), ("S2", "split2.z"))]})
    >>> rec = simulated_record(tbm, s, duration=12.0, dt=1e-3, seed=3)
    >>> table = compare_measurement(tbm, rec, band_hz=(40.0, 100.0)).comparison.to_pandas()
    >>> row = table[table.model_mode == "3"].iloc[0]
    >>> run_hz = float(newmark_frequency(row.model_hz, 1e-3))
    >>> round(float(row.model_hz), 1), bool(row.mac > 0.99), bool(abs(row.identified_hz / run_hz - 1) < 0.01)
    (69.2, True, True)
    """
    values, motion = record.motion()
    if not motion.sensors:
        raise InputError("the sensor file has no motion channel (only torque)", source=record.sensors.source,
                         key="sensors")
    model = model_modes(tbm, record.sensors, band_hz)  # checks the sensors against the model first
    check_band(record, band_hz, key="band")
    seg = record.longest_segment()
    if seg.stop - seg.start < 2:
        raise InputError("no stretch of the record is free of gaps and clipping", source=record.source,
                         key="measured")
    values = values[seg]
    fs = record.sample_rate
    s = OMASettings(**{**(settings or OMASettings()).__dict__, "band_hz": tuple(band_hz)})
    ident = identify(values, fs, motion.channels, settings=s, harmonics=harmonics_of(tbm.machine, band_hz))
    obs = None
    if noise is not None:
        if not (0 <= noise < 1):
            raise InputError(f"the noise must be a fraction of the RMS in [0, 1), got {noise:g}", key="noise")
        rms = values.std(axis=0) / np.sqrt(1.0 + noise**2)  # the signal's RMS: the noise adds in quadrature
        obs = observability(tbm, motion, duration_s=len(values) / fs, sample_rate_hz=fs, channel_rms=rms,
                            noise=noise, band_hz=band_hz, load_seconds=load_seconds)
    comparison = compare_modes(ident, model, frequency_window=frequency_window, observability=obs)
    spectra = _psd(values, fs, motion.channels, band_hz)
    simulated = None
    if simulate_seconds > 0:
        from tbmdyn.analysis.synthetic import simulated_record

        sim = simulated_record(tbm, SensorSet(motion.sensors, motion.source), duration=simulate_seconds,
                               sample_rate_hz=fs, noise=0.0, seed=seed)
        simulated = _psd(sim.values, fs, motion.channels, band_hz)
        simulated = simulated.reindex(spectra.index, method="nearest")
    return MeasuredComparison(record=record, identification=ident, comparison=comparison, spectra=spectra,
                              simulated_spectra=simulated, segment=seg, observability=obs)
