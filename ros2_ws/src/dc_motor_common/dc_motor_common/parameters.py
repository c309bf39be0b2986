"""ROS parameters declared once, on the fields of the settings dataclasses (no rclpy).

A field that is a ROS parameter says so with :func:`parameter`: its default, its unit, the
inclusive range of its descriptor, whether it is read-only, and one line that tells a user
what it does. A field that holds a nested dataclass of parameters (the motor of the
simulator, the law of the controller) says so with :func:`group`, with the prefix of the ROS
names of its fields. :class:`ParameterSet` walks a settings class once and gives the flat
list of its parameters, their values, and the settings rebuilt from changed values; the
rclpy side (descriptors, declaration, the on-set-parameters callback) is
:mod:`dc_motor_common.ros_parameters`, and ``scripts/interfaces_doc.py`` writes the tables
of ``docs/interfaces.md`` from the same list.

Example::

    @dataclass(frozen=True)
    class Settings:
        motor: MotorParameters = group(MotorParameters)
        sample_time: float = parameter(0.001, 'Sample period.', 's', lower=1e-6, upper=1.0)

A rebuilt value is refused with a ``ValueError`` whose message starts with the ROS name of
the parameter: for the wrong ROS type, for what the dataclasses refuse (the message of a
nested dataclass, which only knows its field names, is prefixed with the ROS name), and for
a value outside the descriptor's range, so that what the node accepts and what the pure
rebuild accepts are the same.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, is_dataclass, replace
import math
from typing import (
    Any, Callable, Dict, Generic, Iterator, List, Mapping, Optional, Self, Sequence, Tuple,
    Type, TypeVar, Union)

__all__ = [
    'Parameter', 'ParameterSet', 'ParameterSettings', 'ParameterSpec', 'ParameterValue',
    'group', 'parameter', 'ros_type']

ParameterValue = Union[bool, int, float, str]
Bound = Union[int, float]

T = TypeVar('T')
S = TypeVar('S')

# Keys of the field metadata.
_PARAMETER_KEY = 'dc_motor_common.parameter'
_GROUP_KEY = 'dc_motor_common.group'
_NAME_KEY = 'dc_motor_common.name'
# Bounds of a ROS integer parameter (int64), for an integer range with one side open.
INT64_MIN = -2 ** 63
INT64_MAX = 2 ** 63 - 1


@dataclass(frozen=True)
class ParameterSpec:
    """What a user is told about one parameter, and its descriptor's range.

    Parameters
    ----------
    description : str
        One line for a user: what the parameter does (no unit: see ``unit``).
    unit : str
        Unit of a number (``'s'``, ``'rad/(s^2 V)'``, ``'dimensionless'``, ``'samples'``);
        empty for a bool or a string.
    lower, upper : int or float, optional
        Inclusive range of the descriptor; None for an open side. A strict bound or a
        relation between parameters is checked by the dataclass and told in
        ``constraints``.
    read_only : bool
        True if a change at run time makes no sense.
    constraints : str
        Further constraints in words (``additional_constraints`` of the descriptor).
    """

    description: str
    unit: str = ''
    lower: Optional[Bound] = None
    upper: Optional[Bound] = None
    read_only: bool = True
    constraints: str = ''

    @property
    def text(self) -> str:
        """Description with the unit in brackets, as the descriptor carries it."""
        return f'{self.description} [{self.unit}]' if self.unit else self.description


def parameter(default: T, description: str, unit: str = '', *,
              lower: Optional[Bound] = None, upper: Optional[Bound] = None,
              read_only: bool = True, constraints: str = '', name: str = '') -> T:
    """Return a dataclass field with ``default`` that is a ROS parameter.

    Parameters
    ----------
    default : bool, int, float or str
        Default value; its type is the parameter's ROS type.
    description, unit, lower, upper, read_only, constraints
        See :class:`ParameterSpec`.
    name : str
        ROS name, when it is not the field's name (with the prefix of its group), e.g.
        ``'lockstep.resend_period'`` for a field ``resend_period``.

    Returns
    -------
    dataclasses.Field
        Typed as the default, so that the dataclass field keeps its type.
    """
    if not isinstance(default, (bool, int, float, str)):
        raise TypeError(f'a parameter default must be a bool, int, float or str, got '
                        f'{default!r}')
    spec = ParameterSpec(description, unit, lower, upper, read_only, constraints)
    made: T = field(default=default, metadata={_PARAMETER_KEY: spec, _NAME_KEY: name})
    return made


@dataclass(frozen=True)
class _Group:
    prefix: str
    names: Mapping[str, str]


def group(factory: Callable[[], T], prefix: str = '',
          names: Optional[Mapping[str, str]] = None) -> T:
    """Return a dataclass field holding a nested dataclass whose fields are parameters.

    Parameters
    ----------
    factory : callable
        The nested dataclass (called for the default).
    prefix : str
        Prefix of the ROS names of its fields, e.g. ``'encoder.'``.
    names : mapping, optional
        ROS names that are not ``prefix + field name``, by field name.

    Returns
    -------
    dataclasses.Field
        Typed as the nested dataclass.
    """
    made: T = field(default_factory=factory,
                    metadata={_GROUP_KEY: _Group(prefix, dict(names or {}))})
    return made


def ros_type(value: object) -> str:
    """Return the ROS parameter type of a value: 'bool', 'integer', 'double' or 'string'."""
    if isinstance(value, bool):
        return 'bool'
    if isinstance(value, int):
        return 'integer'
    if isinstance(value, float):
        return 'double'
    if isinstance(value, str):
        return 'string'
    return type(value).__name__


@dataclass(frozen=True)
class Parameter:
    """One ROS parameter of a settings class.

    Attributes
    ----------
    name : str
        ROS name.
    path : tuple of str
        Attributes from the settings to the value, e.g. ``('motor', 'A')``.
    default : bool, int, float or str
        Value in the default settings.
    spec : ParameterSpec
        Unit, range, read-only flag, description and constraints.
    """

    name: str
    path: Tuple[str, ...]
    default: ParameterValue
    spec: ParameterSpec

    @property
    def type_name(self) -> str:
        """ROS type: 'bool', 'integer', 'double' or 'string'."""
        return ros_type(self.default)

    @property
    def bounds(self) -> Optional[Tuple[Bound, Bound]]:
        """Inclusive range of the descriptor, open sides filled; None for no range.

        A bool or a string has none; a number has one when a side is given.
        """
        spec = self.spec
        kind = self.type_name
        if kind not in ('integer', 'double') or (spec.lower is None and spec.upper is None):
            return None
        if kind == 'integer':
            return (INT64_MIN if spec.lower is None else int(spec.lower),
                    INT64_MAX if spec.upper is None else int(spec.upper))
        return (-math.inf if spec.lower is None else float(spec.lower),
                math.inf if spec.upper is None else float(spec.upper))

    def check_type(self, value: object) -> None:
        """Raise ValueError unless ``value`` has the parameter's ROS type."""
        if ros_type(value) != self.type_name:
            raise ValueError(f'{self.name} = {value!r} has the wrong type: must be '
                             f'{self.type_name}')

    def check(self, value: object) -> None:
        """Raise ValueError unless ``value`` has the parameter's ROS type and range."""
        self.check_type(value)
        bounds = self.bounds
        if bounds is not None:
            lower, upper = bounds
            assert isinstance(value, (int, float))  # by its ROS type
            if not lower <= value <= upper:
                unit = f' [{self.spec.unit}]' if self.spec.unit else ''
                raise ValueError(f'{self.name} = {value!r} is out of range: must be in '
                                 f'[{lower:g}, {upper:g}]{unit}')


@dataclass(frozen=True)
class _Node:
    """A dataclass in the tree of a settings class: its parameters and nested groups."""

    leaves: Tuple[Tuple[str, Parameter], ...]  # (field name, parameter)
    groups: Tuple[Tuple[str, '_Node'], ...]  # (field name, nested node)


class ParameterSet(Generic[S]):
    """The ROS parameters of a settings dataclass, in the order of its fields.

    Parameters
    ----------
    settings_type : type
        A dataclass whose fields are all :func:`parameter` or :func:`group` fields, and that
        can be built without arguments (the defaults).

    Raises
    ------
    TypeError
        If a field is neither, or a default is not a ROS parameter value.
    ValueError
        If two fields have the same ROS name.
    """

    def __init__(self, settings_type: Type[S]) -> None:
        self._type = settings_type
        defaults = settings_type()
        found: List[Parameter] = []
        self._tree = self._walk(defaults, '', {}, (), found)
        self.parameters: Tuple[Parameter, ...] = tuple(found)
        self._by_name = {item.name: item for item in self.parameters}
        if len(self._by_name) != len(self.parameters):
            names = [item.name for item in self.parameters]
            twice = sorted({name for name in names if names.count(name) > 1})
            raise ValueError(f'{settings_type.__name__}: ROS names used twice: {twice}')

    @staticmethod
    def _walk(instance: Any, prefix: str, names: Mapping[str, str], path: Tuple[str, ...],
              found: List[Parameter]) -> _Node:
        owner = type(instance).__name__
        leaves = []
        groups = []
        for item in fields(instance):
            value = getattr(instance, item.name)
            spec = item.metadata.get(_PARAMETER_KEY)
            nested = item.metadata.get(_GROUP_KEY)
            if isinstance(spec, ParameterSpec):
                if not isinstance(value, (bool, int, float, str)):
                    raise TypeError(f'{owner}.{item.name}: default {value!r} is not a ROS '
                                    'parameter value')
                name = (names.get(item.name) or item.metadata.get(_NAME_KEY)
                        or prefix + item.name)
                described = Parameter(name, path + (item.name,), value, spec)
                found.append(described)
                leaves.append((item.name, described))
            elif isinstance(nested, _Group) and is_dataclass(value):
                groups.append((item.name, ParameterSet._walk(
                    value, nested.prefix, nested.names, path + (item.name,), found)))
            else:
                raise TypeError(
                    f'{owner}.{item.name} is not described as a ROS parameter: declare it '
                    'with dc_motor_common.parameters.parameter(default, description, unit, '
                    '...) or group(...)')
        return _Node(tuple(leaves), tuple(groups))

    @property
    def settings_type(self) -> Type[S]:
        """The settings dataclass."""
        return self._type

    @property
    def names(self) -> Tuple[str, ...]:
        """ROS names, in order."""
        return tuple(self._by_name)

    def __iter__(self) -> Iterator[Parameter]:
        """Iterate over the parameters, in order."""
        return iter(self.parameters)

    def __len__(self) -> int:
        """Return the number of parameters."""
        return len(self.parameters)

    def __getitem__(self, name: str) -> Parameter:
        """Return the parameter of ROS name ``name``."""
        return self._by_name[name]

    def __contains__(self, name: object) -> bool:
        """Return True if ``name`` is the ROS name of a parameter of the set."""
        return name in self._by_name

    def values(self, settings: S) -> Dict[str, ParameterValue]:
        """Return the values of ``settings`` keyed by ROS name, in order (see ``build``)."""
        values: Dict[str, ParameterValue] = {}
        for item in self.parameters:
            value: Any = settings
            for attribute in item.path:
                value = getattr(value, attribute)
            values[item.name] = value
        return values

    def defaults(self) -> Dict[str, ParameterValue]:
        """Return the values of the default settings keyed by ROS name."""
        return self.values(self._type())

    def build(self, values: Mapping[str, object], base: Optional[S] = None) -> S:
        """Return ``base`` with the given parameter values, validated.

        Parameters
        ----------
        values : mapping
            Values keyed by ROS name; names that are not parameters of the set are ignored.
        base : settings, optional
            Settings that the missing names are taken from; the defaults by default.

        Returns
        -------
        settings
            A new instance of the settings dataclass.

        Raises
        ------
        ValueError
            If a value has the wrong ROS type, is refused by a dataclass, or is outside the
            descriptor's range; the message starts with the ROS name of the parameter (with
            the names of all the changed ones of a dataclass when only their combination is
            refused).
        """
        given = {name: value for name, value in values.items() if name in self._by_name}
        for name, value in given.items():
            self._by_name[name].check_type(value)
        current = self._type() if base is None else base
        built: S = self._rebuild(current, self._tree, given, nested=False)
        for name, value in given.items():
            self._by_name[name].check(value)
        return built

    def _rebuild(self, instance: Any, node: _Node, given: Mapping[str, object],
                 nested: bool) -> Any:
        """Rebuild one dataclass of the tree with the given values of its parameters."""
        changes: Dict[str, Any] = {}
        named: Dict[str, str] = {}  # field name -> ROS name of the changed leaves
        for attribute, item in node.leaves:
            if item.name in given:
                changes[attribute] = given[item.name]
                named[attribute] = item.name
        for attribute, child in node.groups:
            child_names = _names(child)
            if any(name in given for name in child_names):
                changes[attribute] = self._rebuild(
                    getattr(instance, attribute), child, given, nested=True)
        if not changes:
            return instance
        if not nested:
            # The settings class itself validates with the ROS names in its messages.
            return replace(instance, **changes)
        try:
            return replace(instance, **changes)
        except (TypeError, ValueError) as combined:
            # The nested dataclass names its fields only: find the parameter it refuses.
            for attribute, name in named.items():
                try:
                    replace(instance, **{attribute: changes[attribute]})
                except (TypeError, ValueError) as error:
                    raise ValueError(f'{name}: {error}') from error
            changed = ', '.join(named.values()) or ', '.join(
                name for _, child in node.groups for name in _names(child) if name in given)
            raise ValueError(f'{changed}: {combined}') from combined


def _names(node: _Node) -> Sequence[str]:
    """ROS names of the parameters of a node of the tree and of its groups."""
    found = [item.name for _, item in node.leaves]
    for _, child in node.groups:
        found.extend(_names(child))
    return found


_SETS: Dict[type, ParameterSet[Any]] = {}


class ParameterSettings:
    """Base of a settings dataclass whose fields are all ROS parameters.

    Gives the dataclass its :class:`ParameterSet` and the two conversions every node and
    tool needs, so that no settings class writes them again.
    """

    @classmethod
    def parameter_set(cls) -> ParameterSet[Self]:
        """Return the parameters of the class (walked once)."""
        if cls not in _SETS:
            _SETS[cls] = ParameterSet(cls)
        found: ParameterSet[Self] = _SETS[cls]
        return found

    def parameter_values(self) -> Dict[str, ParameterValue]:
        """Return the values keyed by ROS parameter name, in order (see from_parameters)."""
        return self.parameter_set().values(self)

    @classmethod
    def from_parameters(cls, values: Mapping[str, object], base: Optional[Self] = None) -> Self:
        """Build settings from ROS parameter values (see :meth:`ParameterSet.build`).

        Parameters
        ----------
        values : mapping
            Values keyed by ROS parameter name; names that are not parameters are ignored.
        base : settings, optional
            Settings that the missing names are taken from; the defaults by default.

        Returns
        -------
        settings
            The validated settings.

        Raises
        ------
        ValueError
            If a value has the wrong ROS type, is invalid, or is outside the range of its
            descriptor; the message starts with the ROS name of the parameter.
        """
        return cls.parameter_set().build(values, base)
