"""fourd-cosim: 4-D guidance co-simulation of a transport aircraft (FMI 2.0 FMUs in C, SSP master on FMPy)."""

__version__ = "0.1.0"
