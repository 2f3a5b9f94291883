"""The emulated station: one physics world on a simulated clock, and each device served on its real transport
(pseudo-terminals for serial devices, an slcan adapter for CAN, Aravis fake cameras for GigE Vision). Only the
station factory imports this package; drivers never do."""
