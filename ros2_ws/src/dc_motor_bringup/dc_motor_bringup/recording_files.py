"""Recordings read from a MAT or CSV file (the conventions: ``dc_motor_bringup.record``).

The file's variables or columns are named by the caller (``time``, ``position``,
``voltage``; for the EMPS benchmark ``t``, ``qm``, ``vir``): a MAT file is read with
``scipy.io.loadmat`` (MATLAB v5/v7), a CSV file needs a header row.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path
from typing import Any, List, Sequence

from dc_motor_bringup.record import (
    check_finite, DEFAULT_TOLERANCE, FloatArray, Record, RecordError, validated_record,
    VOLTAGE_TIMINGS)
import numpy as np

__all__ = ['load_file']

_CSV_SUFFIXES = ('.csv', '.txt', '.tsv')


def _mat_columns(path: Path, names: Sequence[str]) -> List[FloatArray]:
    import scipy.io

    try:
        available = [entry[0] for entry in scipy.io.whosmat(str(path))]
        data = scipy.io.loadmat(str(path), variable_names=list(names))
    except NotImplementedError as error:
        raise RecordError(f'{path}: {error} (MATLAB v7.3 / HDF5 files are not supported: save '
                          'with -v7)') from error
    except ValueError as error:
        raise RecordError(f'{path}: not a MAT file scipy can read ({error})') from error
    columns = []
    for name in names:
        if name not in data:
            raise RecordError(f'{path}: no variable {name!r} (variables: {available})')
        values = np.asarray(data[name])
        if values.ndim > 2 or (values.ndim == 2 and min(values.shape) != 1):
            raise RecordError(f'{path}: variable {name!r} has shape {values.shape}; a vector '
                              'is needed')
        try:
            columns.append(values.astype(np.float64).ravel())
        except (TypeError, ValueError) as error:
            raise RecordError(f'{path}: variable {name!r} is not numeric') from error
    return columns


def _csv_columns(path: Path, names: Sequence[str]) -> List[FloatArray]:
    with open(path, newline='') as stream:
        lines = [line for line in stream if line.strip() and not line.lstrip().startswith('#')]
    if not lines:
        raise RecordError(f'{path}: empty CSV file')
    try:
        dialect: Any = csv.Sniffer().sniff(lines[0], delimiters=',;\t ')
    except csv.Error:
        dialect = csv.excel
    rows = list(csv.reader(lines, dialect))
    header = [name.strip() for name in rows[0]]
    indices = []
    for name in names:
        if name not in header:
            raise RecordError(f'{path}: no column {name!r} in the header row (columns: '
                              f'{header})')
        indices.append(header.index(name))
    columns: List[List[float]] = [[] for _ in names]
    for row_number, row in enumerate(rows[1:], start=2):
        for column, index in zip(columns, indices):
            try:
                column.append(float(row[index]))
            except (IndexError, ValueError) as error:
                raise RecordError(f'{path}: data row {row_number - 1} (line {row_number} '
                                  f'without comments): column {header[index]!r}: '
                                  f'{error}') from error
    return [np.array(column, dtype=np.float64) for column in columns]


def load_file(path: 'str | os.PathLike[str]', time: str = 'time', position: str = 'position',
              voltage: str = 'voltage', voltage_timing: str = 'command',
              tolerance: float = DEFAULT_TOLERANCE) -> Record:
    """Read a MAT or CSV recording (``dc_motor_bringup.record`` states the conventions).

    Parameters
    ----------
    path : path
        ``.mat`` file, or a CSV file (``.csv``, ``.txt``, ``.tsv``) with a header row
        (delimiter ``,``, ``;``, tab or space; lines starting with ``#`` are skipped).
    time, position, voltage : str
        Names of the variables or columns: time [s], position (any unit), voltage [V].
    voltage_timing : str
        ``'command'`` (held from t_k to t_{k+1}: ``voltage[k] = column[k - 1]``,
        ``voltage[0] = 0``) or ``'applied'`` (over (t_{k-1}, t_k]: taken as it is).
    tolerance : float
        See :func:`check_uniform`.

    Raises
    ------
    RecordError
        A missing variable or column, unequal lengths, or a record that fails validation.
    OSError
        If the file cannot be read.
    """
    path = Path(path)
    if voltage_timing not in VOLTAGE_TIMINGS:
        raise ValueError(f'voltage_timing = {voltage_timing!r} is invalid: must be one of '
                         f'{VOLTAGE_TIMINGS}')
    names = (time, position, voltage)
    if path.suffix.lower() == '.mat':
        columns, kind = _mat_columns(path, names), 'mat'
    elif path.suffix.lower() in _CSV_SUFFIXES:
        columns, kind = _csv_columns(path, names), 'csv'
    else:
        raise RecordError(f'{path}: unknown kind of recording (a .mat or .csv file, or a '
                          'rosbag2 directory with a metadata.yaml)')
    lengths = {name: len(column) for name, column in zip(names, columns)}
    if len(set(lengths.values())) != 1:
        raise RecordError(f'{path}: the variables have different lengths {lengths}')
    t, positions, commands = columns
    check_finite(str(path), names, columns, t)
    if voltage_timing == 'command':
        applied = np.concatenate(([0.0], commands[:-1]))
    else:
        applied = commands
    info = {'format': kind, 'time': time, 'position': position, 'voltage': voltage,
            'voltage_timing': voltage_timing}
    return validated_record(str(path), t, positions, applied, tolerance, info)
