"""Stage 3, the servos: model, identification, tuning and the bus of the HT-S-4315.

Takes in servo model files and register maps (TOML), step logs (CSV), a design's loads (from
:mod:`headdesign.dynamics`) and PID/identify study files. Gives out the servo's simulated
closed loop (the firmware's PID on a geared DC motor carrying its load), identified model files,
tuned gains (python-control) with their step metrics and margins, the firmware configuration
(JSON, schema-checked) and its transactions over an RS485 bus (pyserial), with a pty emulator
of the servos for tests. Imports :mod:`headdesign.design` and :mod:`headdesign.dynamics`.

Modules: :mod:`~.parameters`, :mod:`~.model_file` (servo model files), :mod:`~.servo_load`,
:mod:`~.simulate` (the batched firmware loop), :mod:`~.linear` (python-control models),
:mod:`~.step_log`, :mod:`~.synthetic_logs`, :mod:`~.identify`, :mod:`~.identify_study`,
:mod:`~.step_metrics`, :mod:`~.tune`, :mod:`~.pid_study`, :mod:`~.firmware`, :mod:`~.protocol`,
:mod:`~.bus`, :mod:`~.emulator`; ``_loop`` is the one-sample loop they share.
"""

from ._loop import zoh_coefficients, zoh_step
from .bus import Bus, BusError, Outcome, record_step, recover, write_configuration, write_firmware
from .journal import Journal, JournalError, default_journal
from .emulator import EmulatedServo, Emulator, Faults, PtyServer
from .firmware import (
    DEFAULT_IDS,
    ExportError,
    build_firmware_config,
    count_to_joint,
    encoder_center,
    joint_to_count,
    firmware_file_doc,
    offset_count,
    load_firmware,
    load_tuning,
    shipped_gains,
    validate_firmware,
)
from .identify import CURRENT_FREE, POSITION_FREE, IdentificationResult, fit_servo_model, lumped
from .identify_study import IdentifyStudy, IdentifyStudyResult, load_identify_study, run_identify_study
from .linear import build_closed_loop_nlsys, build_loop_tf, build_pid_tf, build_plant_dtf, build_plant_tf, initial_state
from .model_file import load_servo_model, save_servo_model, servo_model_text
from .parameters import RATINGS, FirmwareScale, ServoModel, ServoModelError, ServoParameters
from .pid_study import PidResult, PidStudy, ServoTuning, load_pid, load_pid_study, run_pid_study, tuned_gains
from .protocol import ProtocolError, RegisterMap, RegisterMapError, load_register_map
from .servo_load import ServoLoad, compute_servo_load
from .simulate import Gains, StepResponse, delay_command, simulate, step_command
from .step_log import LogError, StepLog, load_log, log_text, save_log
from .step_metrics import StepMetrics, StepSpec, compute_step_metrics
from .synthetic_logs import generate_logs
from .tune import TuneOutcome, check_robustness, compute_margins, compute_minimum_move_time, tune_optimizer, tune_paper_procedure, verify

__all__ = [
    "CURRENT_FREE", "DEFAULT_IDS", "POSITION_FREE", "RATINGS",
    "Bus", "BusError", "EmulatedServo", "Emulator", "ExportError", "Faults", "FirmwareScale", "Gains", "IdentificationResult",
    "IdentifyStudy", "IdentifyStudyResult", "LogError", "Outcome", "PidResult", "PidStudy", "ProtocolError", "PtyServer",
    "RegisterMap", "RegisterMapError", "ServoLoad", "ServoModel", "ServoModelError", "ServoParameters", "ServoTuning",
    "StepLog", "StepMetrics", "StepResponse", "StepSpec", "TuneOutcome",
    "build_closed_loop_nlsys", "build_firmware_config", "build_loop_tf", "build_pid_tf", "build_plant_dtf", "build_plant_tf",
    "check_robustness", "compute_margins", "compute_minimum_move_time", "compute_servo_load", "compute_step_metrics",
    "count_to_joint", "delay_command", "encoder_center", "fit_servo_model", "generate_logs", "initial_state", "joint_to_count", "offset_count",
    "load_firmware", "load_identify_study", "load_log", "load_pid", "load_pid_study", "load_register_map", "load_servo_model",
    "lumped", "record_step", "run_identify_study", "run_pid_study", "save_log", "save_servo_model", "servo_model_text", "log_text", "simulate", "step_command",
    "tune_optimizer", "tune_paper_procedure", "tuned_gains", "shipped_gains", "load_tuning", "firmware_file_doc", "validate_firmware", "verify", "write_configuration",
    "write_firmware", "zoh_coefficients", "zoh_step", "recover", "Journal", "JournalError", "default_journal",
]
