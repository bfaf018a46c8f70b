"""Virtual patients: sources of the interaction torque τ_h (names load on first use: :mod:`aan._lazy`)."""

from .._lazy import lazy

__getattr__, __dir__, __all__ = lazy(__name__, {
    "ConstantTorque": "torque",
    "CaoPiecewiseTorque": "torque",
    "ImpedanceHuman": "human",
    "HumanCohort": "human",
    "limb_loaded_links": "human",
    "MusclePatient": "muscle",
    "MuscleEstimate": "muscle",
    "Population": "cohort",
    "PopulationParam": "cohort",
    "Cohort": "cohort",
    "CohortPatient": "cohort",
    "MuscleCohortPatient": "muscle_cohort",
    "EMGEstimate": "muscle_cohort",
    "prepare_subjects": "muscle_cohort",
})
