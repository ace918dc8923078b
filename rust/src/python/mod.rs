//! PyO3 layer (feature `python`): conversions, exceptions and GIL-released loops only.
