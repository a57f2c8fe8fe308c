"""`autocal verify`: the verification procedure run (or a recording evaluated) with the calibration in force, and the certificate."""

import pathlib
import shutil
import sys
import threading

from autocal import rig, store_commands


def add_parser(sub):
    ver = sub.add_parser("verify", help="run the verification procedure with the calibration applied: PASS or FAIL")
    where = ver.add_mutually_exclusive_group()
    where.add_argument("--sim", action="store_true", help="the simulated rig (same seed: the same unit)")
    where.add_argument("--imu-port", metavar="P", help="serial port of the sensor unit (real rig)")
    where.add_argument("--offline", metavar="RUN", help="evaluate a recorded run directory instead of running one")
    ver.add_argument("--table-port", metavar="P", help="serial port of the ESP301 (real rig)")
    ver.add_argument("--unit", metavar="UNIT", help="the unit (default: sim or unit)")
    ver.add_argument("--calibration", metavar="FILE",
                     help="calibration file to apply (default: the unit's calibration in force in the store)")
    ver.add_argument("--procedure", metavar="F", help="verification procedure (default: the shipped verification.yaml)")
    ver.add_argument("--layout", metavar="F", help="layout file of the sensor unit (default: the rig file's)")
    ver.add_argument("--params", metavar="F", help="rig parameter file (default: the installed config/rig.yaml)")
    ver.add_argument("--out", metavar="DIR", help="root of the run directories (default: ./runs)")
    ver.add_argument("--seed", type=int, help="simulated rig: seed of the error model and the noise")
    store_commands.add_store_option(ver)
    rig.add_rig_option(ver)


def _error(message):
    from autocal.commands import UserError
    return UserError(message)


def rig_errors(params, params_file):
    """The uncertainty budget's rig figures from the rig file's `uncertainty` section."""
    from autocal_store.uncertainty import RigErrors
    try:
        return RigErrors.from_params(params.get("uncertainty", {}))
    except ValueError as exc:
        raise _error(f"{params_file}: {exc}") from None


def _calibration_in_force(args, store):
    """(Calibration, its run id, where it came from): --calibration FILE or the store's latest of the unit."""
    from autocal_core import calibration as calibration_file
    from autocal_store import export
    from autocal_store.store import StoreError
    if args.calibration:
        try:
            cal = calibration_file.load(args.calibration)
        except calibration_file.CalibrationError as exc:
            raise _error(str(exc)) from None
        return cal, cal.run or "", str(pathlib.Path(args.calibration).resolve())
    try:
        record = store.calibration_at(args.unit)
    except StoreError as exc:
        raise _error(f"{exc}: calibrate it first, or give --calibration FILE") from None
    return export.calibration_of(record), record.run, f"store {store.display}"


def _observations(run_dir):
    from calib_solver import observations
    path = pathlib.Path(run_dir) / "observations.csv"
    if path.exists():
        try:
            return observations.read(path)
        except observations.ObservationError as exc:
            raise _error(str(exc)) from None
    from autocal_core.recording import RecordingError
    from calib_sequencer.replay import observations_from_bag
    try:
        return observations_from_bag(run_dir)
    except (RecordingError, ValueError, OSError) as exc:
        raise _error(f"{run_dir}: no observations.csv and no usable recording ({exc})") from None


def _procedure(path, params, params_file):
    from autocal.commands import _plan
    return _plan(path, params, params_file)


def verify(args):
    from autocal.commands import _check_error_model, _layout_path, _params, run_procedure
    from autocal_store import runs, verification
    params_file, params = _params(args)
    rig_errors(params, params_file)
    if args.offline:
        run_dir = pathlib.Path(args.offline).resolve()
        if not run_dir.is_dir():
            raise _error(f"{run_dir}: no such run directory")
        # The recording's own unit unless --unit says otherwise.
        args.unit = args.unit or runs.read_run_file(run_dir).get("unit") or runs.unit_of_directory(run_dir) or "unit"
        procedure_path = pathlib.Path(args.procedure) if args.procedure else run_dir / "procedure.yaml"
        plan = _procedure(procedure_path, params, params_file)
        layout = _layout_path(args, params)
    else:
        args.unit = args.unit or ("sim" if args.sim else "unit")
        procedure_path = pathlib.Path(args.procedure) if args.procedure else rig.share_file(
            "calib_sequencer", "procedures", "verification.yaml")
        plan = _procedure(procedure_path, params, params_file)
        layout = _layout_path(args, params)
        if args.sim:
            _check_error_model(params, layout)
            # The unit as it was at its last calibration (the simulator ages it by run_drift per run).
            args.run_index = max(store_commands.runs_before(args, args.unit) - 1, 0)
    if not plan.procedure.acceptance:
        raise _error(f"{procedure_path}: acceptance: missing (a verification procedure states its limits: "
                     f"acceptance: {{accel_mg: ..., gyro_deg_s: ...}})")
    with store_commands.open_store(args) as store:
        cal, cal_run, cal_source = _calibration_in_force(args, store)
    if not args.offline:
        out = pathlib.Path(args.out or params.get("calib_sequencer", {}).get("output_root") or "runs").resolve()
        result, _ = run_procedure(args, procedure_path, plan, params_file, params, layout, out, args.unit,
                                  lambda result, rig_: 0)
        if not (result and result.run_directory and (pathlib.Path(result.run_directory) / "observations.csv").exists()):
            raise _error(f"verification run failed: {result.message if result else 'no result'}")
        run_dir = pathlib.Path(result.run_directory)
        _set_aside_solver_outputs(run_dir)
    obs = _observations(run_dir)
    try:
        outcome = verification.evaluate(
            obs, cal, plan.procedure.acceptance, unit=args.unit, run=run_dir.name,
            procedure={"name": plan.procedure.name, "sha256": plan.procedure.sha256},
            calibration_run=cal_run, calibration_source=cal_source)
    except verification.VerificationError as exc:
        raise _error(f"{procedure_path}: {exc}") from None
    _write_result(run_dir, outcome)
    print(f"run directory: {run_dir}")
    print(verification.summary(outcome))
    if not args.offline or not (run_dir / runs.RUN_FILE).exists():
        store_commands.record_run_file(args, run_dir, layout, kind="verification")
    store_commands.store_record(args, run_dir)
    _certificates(args, params, params_file, cal_run, outcome, run_dir)
    return 0 if outcome["status"] == "PASS" else 1


def _set_aside_solver_outputs(run_dir):
    """The sequencer asks the solver for a fit of every run; a verification's own fit is not the calibration
    under test, so its files move into solver_fit/ (kept, but never mistaken for the calibration)."""
    names = ("calibration.yaml", "calConsts.h", "calConsts.c", "report.html")
    present = [n for n in names if (run_dir / n).exists()]
    if present:
        (run_dir / "solver_fit").mkdir(exist_ok=True)
        for name in present:
            (run_dir / name).replace(run_dir / "solver_fit" / name)


def _write_result(run_dir, outcome):
    from autocal_store import runs
    return runs.write_verification_file(run_dir, outcome)


def _certificates(args, params, params_file, cal_run, outcome, run_dir):
    """The certificate of the verified calibration, with the result, into the verification's run directory and,
    when it is on this machine, the calibration's own."""
    from autocal_store import certificate, export
    from autocal_store.store import StoreError
    errors = rig_errors(params, params_file)
    with store_commands.open_store(args) as store:
        try:
            record = store.calibration_at(args.unit)
        except StoreError:
            return
        if cal_run and record.run != cal_run:
            matches = [r for r in store.records(args.unit) if r.run == cal_run]
            if not matches:
                return
            record = matches[-1]
    cal = export.calibration_of(record)
    targets = [run_dir]
    if record.run_directory and pathlib.Path(record.run_directory).is_dir():
        targets.append(pathlib.Path(record.run_directory))
    for target in targets:
        html_file, pdf_file, problem = certificate.write(target, record, cal, errors, outcome)
        print(f"certificate: {pdf_file or html_file}")
        if problem:
            print(f"autocal: {problem}", file=sys.stderr)


def write_certificate(args, run_dir):
    """The certificate of a calibration just stored (not verified yet) into its run directory."""
    html_file, lines = _certificate(args, run_dir)
    _say(lines)
    return html_file


def _certificate(args, run_dir, calibration=None, into=None):
    """(certificate.html or None, [(line, to stderr)]): the certificate written, what to tell the user.

    calibration: the run's calibration file when not (yet) its calibration.yaml; into: where the files go
    (default the run directory); the lines name them in the run directory all the same.
    """
    from autocal.commands import _params
    from autocal_store import certificate, export, runs
    from autocal_store.store import StoreError
    params_file, params = _params(args)
    errors = rig_errors(params, params_file)
    try:
        record = runs.calibration_record(run_dir, calibration_path=calibration)
        cal = export.calibration_of(record)
    except StoreError as exc:
        return None, [(f"autocal: no certificate: {exc}", True)]
    html_file, pdf_file, problem = certificate.write(into or run_dir, record, cal, errors, None)
    shown = pathlib.Path(run_dir) / pathlib.Path(pdf_file or html_file).name
    return html_file, [(f"certificate: {shown}", False)] + ([(f"autocal: {problem}", True)] if problem else [])


def _say(lines):
    for line, error in lines:
        print(line, file=sys.stderr if error else sys.stdout)


class CertificateWriter:
    """write_certificate in a thread of its own: Chromium prints the PDF (a second or more) while the command
    goes on. finish() waits for it and tells the user, so the certificate exists when the command exits.

    staged: the solve's calibration staged in the run's .solve/ while the closing steps still run (the run has
    not succeeded yet): run.yaml is written (before(), the command's part of the record) and the certificate
    goes into the run's .certificate/; finish() moves it beside the calibration once the run has succeeded,
    discard() removes it when the run did not.
    """

    STAGING = ".certificate"

    def __init__(self, args, run_dir, staged=None, before=None):
        self.run_dir = pathlib.Path(run_dir)
        self.staging = self.run_dir / self.STAGING if staged else None
        self._outcome = None
        self.prepared = threading.Event()   # before() has run (run.yaml is written), or failed
        self.prepare_failed = False
        self._thread = threading.Thread(target=self._write, args=(args, staged, before), name="certificate")
        self._thread.start()

    def _write(self, args, staged, before):
        try:
            try:
                if before is not None:
                    before()
            except Exception:
                self.prepare_failed = True
                raise
            finally:
                self.prepared.set()
            calibration = None
            if staged:
                self.staging.mkdir(exist_ok=True)
                calibration = self._copy(pathlib.Path(staged))
            self._outcome = _certificate(args, self.run_dir, calibration, self.staging)
        except Exception as exc:  # noqa: BLE001 - handed to finish(), raised in the command's own thread
            self._outcome = exc

    def _copy(self, staged):
        """A copy of the staged calibration: the sequencer moves the file beside the bag when the run succeeds,
        which may be now (a solve that ended after the steps)."""
        copy = self.staging / "calibration.yaml"
        for source in (staged, self.run_dir / staged.name):
            try:
                shutil.copyfile(source, copy)
                return copy
            except FileNotFoundError:
                continue
        raise FileNotFoundError(f"{staged}: the staged calibration is gone (and not in {self.run_dir})")

    def finish(self):
        self._thread.join()
        if isinstance(self._outcome, BaseException):
            self.discard()
            raise self._outcome
        html_file, lines = self._outcome
        if self.staging is not None:
            if html_file is not None:
                from autocal_store import certificate
                for name in (certificate.HTML_NAME, certificate.PDF_NAME):
                    if (self.staging / name).exists():
                        (self.staging / name).replace(self.run_dir / name)
                html_file = self.run_dir / certificate.HTML_NAME
            self.discard()
        _say(lines)
        return html_file

    def discard(self):
        """A staged certificate of a run that did not succeed: its files go (waits for the writing first)."""
        self._thread.join()
        if self.staging is not None:
            shutil.rmtree(self.staging, ignore_errors=True)


class RunCertificate:
    """The certificate of one `autocal calibrate` run, begun as early as it can be.

    staged() (the run's feedback names the solve's staged calibration) begins it while the closing steps run;
    result() keeps it when the run succeeded, drops it otherwise, and begins it then when it was not begun;
    finish() waits for it and tells the user. A run that never gave its result keeps no certificate.
    """

    def __init__(self, args, layout):
        self.args, self.layout = args, layout
        self._lock = threading.Lock()
        self._writer = None
        self._open = True   # no result yet: staged() may still begin the certificate

    def _record_run_file(self, run_dir):
        store_commands.record_run_file(self.args, run_dir, self.layout)

    def staged(self, run_directory, calibration):
        with self._lock:
            if not self._open or self._writer is not None or not pathlib.Path(run_directory).is_dir():
                return
            self._writer = CertificateWriter(self.args, run_directory, staged=calibration,
                                             before=lambda: self._record_run_file(run_directory))

    def result(self, result):
        """True when the run succeeded: its run.yaml is written and its certificate under way."""
        with self._lock:
            self._open = False
            writer = self._writer
        succeeded = bool(result.success and result.run_directory and pathlib.Path(result.run_directory).is_dir())
        if writer is not None:
            writer.prepared.wait()
            if not succeeded or writer.prepare_failed or writer.run_dir != pathlib.Path(result.run_directory):
                writer.discard()
                writer = None
        if succeeded and writer is None:
            self._record_run_file(result.run_directory)
            writer = CertificateWriter(self.args, result.run_directory)
        self._writer = writer
        return succeeded

    @property
    def started(self):
        return self._writer is not None

    def finish(self):
        with self._lock:
            open_, self._open = self._open, False
            writer, self._writer = self._writer, None
        if writer is None:
            return None
        if open_:
            writer.discard()
            return None
        return writer.finish()
