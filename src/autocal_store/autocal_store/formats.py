"""The export formats' names, without the exporters (the command line's parser needs only these)."""

FORMATS = ("autocal", "imucal-json", "kalibr", "calconsts")
