"""``limbtrack convert``: other tools' recordings (Xsens, APDM, a mapped table) as a limbtrack
recording."""

from __future__ import annotations

import argparse

from limbtrack.cli.common import add_model, check_writes, command, model_input, positive


def _pair(what: str):  # type: ignore[no-untyped-def]
    def parse(text: str) -> tuple[str, str]:
        key, eq, value = (p.strip() for p in text.partition("="))
        if not eq or not key or not value:
            raise argparse.ArgumentTypeError(f"{text!r}: expected {what}")
        return key, value

    return parse


def add_parser(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register ``convert``."""
    from limbtrack.io.formats import SOURCES

    formats = "; ".join(f"{m.NAME}: {m.DESCRIPTION}" for m in SOURCES.values())
    cnv = command(
        commands,
        "convert",
        help="convert Xsens, APDM or other tools' recordings into a limbtrack recording",
        description=("Convert other tools' recordings into one limbtrack recording "
        "(CSV, or Parquet for a name ending in .parquet) for the model's sensors: readings in "
        "rad/s and m/s^2, magnetometers divided by the local field strength (each sensor's "
        "median norm, or --field-strength) and multiplied by the norm of the model's field. "
        "A file of one sensor is named for the model as SENSOR=FILE; the sensors of a file "
        "of several (APDM) by --sensor SENSOR=LABEL. Samples of different files are matched "
        "by packet counter (Xsens MT Manager) or by time, to the nearest sample (Xsens DOT, "
        f"APDM, mapped tables); what has no counterpart is left out and counted. Formats: "
        f"{formats}."),
        epilog="examples:\n"
        "  limbtrack convert upperarm=MT_01_00B421E6.txt forearm=MT_01_00B421ED.txt -o rec.csv\n"
        "  limbtrack convert upperarm=ua_D4CA6EF17860.csv forearm=fa_D4CA6EF177E4.csv "
        "-o rec.parquet\n"
        "  limbtrack convert opal.h5 --sensor 'upperarm=Right Upper Arm' "
        "--sensor 'forearm=Right Wrist' -o rec.csv\n"
        "  limbtrack convert log.csv --mapping my_imus.toml -o rec.csv\n"
        "  limbtrack convert upperarm=ua.txt forearm=fa.txt --unit gyr=deg/s --field-strength "
        "1 -o rec.csv",
    )
    cnv.add_argument("inputs", nargs="+", metavar="[SENSOR=]FILE",
                     help="recordings to convert; SENSOR= names the model sensor a file of one "
                     "sensor holds")
    cnv.add_argument("-o", "--output", default="-", metavar="REC.csv|REC.parquet",
                     help="where to write the recording (default: standard output)")
    cnv.add_argument("--format", choices=list(SOURCES),
                     help="format of every input (default: from --mapping, else what each "
                     "file's first bytes show)")
    cnv.add_argument("--mapping", metavar="MAP.toml",
                     help="column mapping of a delimited table: source columns, units, time "
                     "(see docs/formats.md)")
    add_model(cnv)
    cnv.add_argument("--sensor", type=_pair("SENSOR=LABEL"), action="append", default=[],
                     metavar="SENSOR=LABEL",
                     help="the model sensor that the file's sensor labelled LABEL is (an APDM "
                     "label, a DOT tag, an MT device id); repeatable")
    cnv.add_argument("--unit", type=_pair("CHANNEL=UNIT"), action="append", default=[],
                     metavar="CHANNEL=UNIT",
                     help="unit of a channel in every input, over the format's own: gyr=rad/s "
                     "or deg/s, acc=m/s^2 or g, mag=uT, nT, mT, T, Gauss, mGauss or "
                     "normalized; repeatable")
    cnv.add_argument("--field-strength", metavar="VALUE[UNIT]",
                     help="the local magnetic field's strength, e.g. 48uT, or a plain number in "
                     "the magnetometers' own unit (default: each magnetometer's median norm)")
    cnv.add_argument("--rate", type=positive, metavar="HZ",
                     help="sample rate of files whose samples carry no time (an MT export "
                     "without SampleTimeFine and without an Update Rate comment)")
    cnv.set_defaults(run=_convert)


def _convert(args: argparse.Namespace) -> int:
    import warnings

    from limbtrack.body.model import load_model
    from limbtrack.body.spec import without_channels
    from limbtrack.io.convert import convert
    from limbtrack.io.formats.sources import Input
    from limbtrack.io.recording import save_recording
    from limbtrack.tracking.checks import InputWarning, check_readings

    inputs = [Input.parse(text) for text in args.inputs]
    check_writes([("the recording", args.output)],
                 [*(("a file it is made from", i.path) for i in inputs),
                  ("the mapping", args.mapping), model_input(args.model)])
    names: dict[str, str] = {}
    for sensor, label in args.sensor:
        if sensor in names:
            raise ValueError(f"--sensor {sensor} is given twice")
        names[sensor] = label
    units: dict[str, str] = {}
    for channel, unit in args.unit:
        if channel in units:
            raise ValueError(f"--unit {channel} is given twice")
        units[channel] = unit
    model = load_model(args.model)
    recording = convert(inputs, model, format=args.format, mapping=args.mapping, names=names,
                        units=units, field_strength=args.field_strength, rate=args.rate)
    # What tracking would leave out, said now, while the units can still be chosen again.
    absent = [c[:-2] for c in model.measurement_columns() if c not in recording.columns]
    checked = without_channels(model, list(dict.fromkeys(absent))) if absent else model
    for finding in check_readings(checked, recording.select(checked.measurement_columns())):
        warnings.warn(InputWarning(f"{args.output}: when tracked, {finding.message}"),
                      stacklevel=1)
    save_recording(args.output, recording)
    return 0
