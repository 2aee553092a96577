"""MIT Lincoln Laboratory uncorrelated encounter models: read, sample, build tracks.

Public API::

    from muas.data.encounter_model import load_encounter_model, sample_track

    model = load_encounter_model("rotorcraft")          # or a file path
    track = sample_track(model, np.random.default_rng(0), 120.0, altitude_layer=1)
    track.positions_m, track.velocities_mps              # (T, 3) m, m/s ENU

Shipped models: ``fwse-1200exclude``, ``fwse-1200only``, ``rotorcraft`` (see
``docs/encounter-model.md`` for the format, units, sampling and citation).
"""

from muas.data.encounter_model.model_file import (
    ROLES,
    SECTIONS,
    SHIPPED_MODELS,
    EncounterModel,
    EncounterModelError,
    load_encounter_model,
    model_directory,
    read_encounter_model,
    resolve_model,
    shipped_model_names,
)
from muas.data.encounter_model.network import BayesianNetwork
from muas.data.encounter_model.tracks import (
    MODEL_STEP_S,
    RATE_ROLES,
    TO_SI,
    InitialStates,
    Track,
    TrackBatch,
    as_model,
    check_altitude_layer,
    sample_initial_states,
    sample_rates,
    sample_track,
    sample_tracks,
    tracks_frame,
    tracks_to_table,
    values_in_bins,
)

__all__ = [
    "MODEL_STEP_S",
    "RATE_ROLES",
    "ROLES",
    "SECTIONS",
    "SHIPPED_MODELS",
    "TO_SI",
    "BayesianNetwork",
    "EncounterModel",
    "EncounterModelError",
    "InitialStates",
    "Track",
    "TrackBatch",
    "as_model",
    "check_altitude_layer",
    "load_encounter_model",
    "model_directory",
    "read_encounter_model",
    "resolve_model",
    "sample_initial_states",
    "sample_rates",
    "sample_track",
    "sample_tracks",
    "shipped_model_names",
    "tracks_frame",
    "tracks_to_table",
    "values_in_bins",
]
