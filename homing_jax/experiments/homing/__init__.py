"""The homing report's DQN study: its program of flat keys over the generic preset
(``build``) and the report's presets (``presets``)."""
