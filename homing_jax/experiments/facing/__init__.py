"""The DSOM paper's facing study: its program (``build``), presets, sample sets (``data``,
``collect``, ``cache``), the perception-table task (``table``), the paper's test protocol
(``protocol``), and the calibration and optimum behind its reference levels."""
