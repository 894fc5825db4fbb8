"""Message definitions from the generated Python classes: ``ros2 interface show``, and filling a
message from a YAML dictionary (``ros2 topic pub``), like rosidl_runtime_py.set_message_fields."""
import importlib
import re

from ros2_common import CliError, interface_class

# IDL type names (SLOT_TYPES) -> the names a .msg file uses
_MSG_NAMES = {
    'double': 'float64', 'float': 'float32', 'long double': 'float128', 'boolean': 'bool', 'octet': 'byte',
    'short': 'int16', 'long': 'int32', 'long long': 'int64',
    'unsigned short': 'uint16', 'unsigned long': 'uint32', 'unsigned long long': 'uint64',
}
_FLOATS = ('float', 'double', 'long double')
_INTEGERS = ('short', 'long', 'long long', 'unsigned short', 'unsigned long', 'unsigned long long',
             'int8', 'int16', 'int32', 'int64', 'uint8', 'uint16', 'uint32', 'uint64')


def _defs():
    import rosidl_parser.definition as definition

    return definition


def slot_class(slot):
    """NamespacedType -> the Python message class."""
    module = importlib.import_module('.'.join(slot.namespaces))
    return getattr(module, slot.name)


def type_string(slot):
    """A SLOT_TYPES entry -> its .msg spelling ('float64[3]', 'std_msgs/Header', 'string<=8', ...)."""
    d = _defs()
    if isinstance(slot, d.BasicType):
        return _MSG_NAMES.get(slot.typename, slot.typename)
    if isinstance(slot, d.NamespacedType):
        return f'{slot.namespaces[0]}/{slot.name}'
    if isinstance(slot, d.NamedType):
        return slot.name
    if isinstance(slot, (d.BoundedString, d.BoundedWString)):
        base = 'wstring' if isinstance(slot, d.AbstractWString) else 'string'
        return f'{base}<={slot.maximum_size}'
    if isinstance(slot, d.AbstractWString):
        return 'wstring'
    if isinstance(slot, d.AbstractString):
        return 'string'
    if isinstance(slot, d.Array):
        return f'{type_string(slot.value_type)}[{slot.size}]'
    if isinstance(slot, d.BoundedSequence):
        return f'{type_string(slot.value_type)}[<={slot.maximum_size}]'
    if isinstance(slot, d.UnboundedSequence):
        return f'{type_string(slot.value_type)}[]'
    return str(slot)


def _constants(cls):
    """[(type, NAME, value)] of a message class's constants (types from the installed .msg if found)."""
    meta = type(cls)
    values = next((v for k, v in vars(meta).items() if k.endswith('__constants')), None) or {}
    if not values:
        return []
    types = {}
    try:
        from ament_index_python.packages import get_package_share_directory

        package = cls.__module__.split('.')[0]
        path = f'{get_package_share_directory(package)}/msg/{cls.__name__}.msg'
        with open(path) as f:
            for line in f:
                m = re.match(r'\s*([\w/\[\]<=]+)\s+([A-Z][A-Z0-9_]*)\s*=', line)
                if m:
                    types[m.group(2)] = m.group(1)
    except Exception:   # no .msg installed: infer the type from the value
        pass
    out = []
    for name, value in values.items():
        kind = types.get(name) or ('bool' if isinstance(value, bool) else 'int64' if isinstance(value, int)
                                   else 'float64' if isinstance(value, float) else 'string')
        out.append((kind, name, value))
    return out


def definition_lines(cls, indent=0):
    """The fields of a message class, nested message types expanded one tab deeper (like the real tool)."""
    d = _defs()
    lines = []
    tab = '\t' * indent
    for kind, name, value in _constants(cls):
        if isinstance(value, bytes):
            value = int.from_bytes(value, 'little')
        shown = f'"{value}"' if isinstance(value, str) else value
        lines.append(f'{tab}{kind} {name}={shown}')
    for (field, _), slot in zip(cls.get_fields_and_field_types().items(), cls.SLOT_TYPES):
        lines.append(f'{tab}{type_string(slot)} {field}')
        inner = slot.value_type if isinstance(slot, d.AbstractNestedType) else slot
        if isinstance(inner, d.NamespacedType):
            lines += definition_lines(slot_class(inner), indent + 1)
    return lines


_PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32',
               'uint32', 'int64', 'uint64', 'string', 'wstring'}


def _interface_file(package, kind, name):
    """The installed .msg / .srv text, or None (no ament index entry or file: a ROS without sources)."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

        with open(f'{get_package_share_directory(package)}/{kind}/{name}.{kind}') as f:
            return f.read()
    except (ImportError, LookupError, OSError, PackageNotFoundError):
        return None


def _strip_comment(line):
    """The line without its comment (a '#' inside a quoted default value is kept)."""
    quote = None
    for i, c in enumerate(line):
        if quote:
            quote = None if c == quote else quote
        elif c in '\'"':
            quote = c
        elif c == '#':
            return line[:i].rstrip()
    return line.rstrip()


def _nested_type(field_type, package):
    """(package, Name) of a field's message type, or None for a primitive."""
    base = re.sub(r'\[.*\]$', '', field_type).split('<=')[0]
    if base in _PRIMITIVES:
        return None
    if '/' in base:
        pkg, name = base.split('/', 1)
        return pkg, name.split('/')[-1]
    return ('std_msgs', 'Header') if base == 'Header' else (package, base)


def text_lines(text, package, indent=0, comments=True, nested_comments=False):
    """The lines of an interface file as the real ``ros2 interface show`` prints them: the file as it
    is (comments carry the units), each field of a message type followed by that type's definition one
    tab deeper (without comments, unless ``nested_comments``); None if a nested type's file is missing."""
    lines = []
    for raw in text.splitlines():
        code = _strip_comment(raw)
        if comments:
            line = raw.rstrip()
        elif code.strip():
            line = code
        else:
            continue
        lines.append('\t' * indent + line)
        words = code.split()
        if len(words) >= 2 and '=' not in words[1] and not words[0].startswith('-'):
            nested = _nested_type(words[0], package)
            if nested is not None:
                inner = _interface_file(nested[0], 'msg', nested[1])
                if inner is None:
                    return None
                inner_lines = text_lines(inner, nested[0], indent + 1, nested_comments, nested_comments)
                if inner_lines is None:
                    return None
                lines += inner_lines
    return lines


def cmd_interface_show(args):
    type_name = args.type
    parts = type_name.split('/')
    kind = parts[1] if len(parts) == 3 else 'msg'
    if kind not in ('msg', 'srv'):
        raise CliError(f"Unknown interface kind '{kind}' in '{type_name}' (supported: msg, srv)")
    try:
        cls = interface_class(type_name, (kind,))
    except CliError:
        raise CliError(f"Could not find the interface '{type_name}'") from None
    text = _interface_file(parts[0], kind, parts[-1])
    lines = None
    if text is not None:
        lines = text_lines(text, parts[0], comments=not args.no_comments, nested_comments=args.all_comments)
    if lines is None:    # no interface files installed: the fields from the generated classes
        if kind == 'srv':
            lines = definition_lines(cls.Request) + ['---'] + definition_lines(cls.Response)
        else:
            lines = definition_lines(cls)
    print('\n'.join(lines))
    return 0


# ---------------------------------------------------------------------------- filling from YAML
def _msg_type_name(cls):
    return f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}"


def _basic_value(slot, value, path):
    d = _defs()
    if isinstance(slot, d.AbstractGenericString):
        if isinstance(value, (bool, int, float)):
            return str(value)
        if not isinstance(value, str):
            raise CliError(f"Failed to populate field '{path}': expected a string, got {value!r}")
        return value
    typename = slot.typename
    if typename in _FLOATS:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise CliError(f"Failed to populate field '{path}': expected a number ({type_string(slot)}), got {value!r}")
        return float(value)
    if typename in _INTEGERS:
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if isinstance(value, bool) or not isinstance(value, int):
            raise CliError(f"Failed to populate field '{path}': expected an integer ({type_string(slot)}), "
                           f"got {value!r}")
        return value
    if typename == 'boolean':
        if isinstance(value, bool) or value in (0, 1):
            return bool(value)
        raise CliError(f"Failed to populate field '{path}': expected true or false, got {value!r}")
    if typename == 'octet':
        if isinstance(value, int) and not isinstance(value, bool) and 0 <= value <= 255:
            return bytes([value])
        if isinstance(value, bytes) and len(value) == 1:
            return value
        raise CliError(f"Failed to populate field '{path}': expected a byte (0-255), got {value!r}")
    return value   # char / wchar: the message's setter checks it


def _field_value(slot, value, path, now):
    d = _defs()
    if isinstance(slot, d.NamespacedType):
        return fill_message(slot_class(slot), value, now, path)
    if isinstance(slot, d.AbstractNestedType):
        if not isinstance(value, (list, tuple)):
            raise CliError(f"Failed to populate field '{path}': expected a list ({type_string(slot)}), got {value!r}")
        return [_field_value(slot.value_type, v, f'{path}[{i}]', now) for i, v in enumerate(value)]
    return _basic_value(slot, value, path)


def fill_message(cls, values, now=None, path=''):
    """A new ``cls`` message with the fields of the (YAML-parsed) dict ``values`` set recursively.

    Like the real tool, ``now`` stands for the current time in a builtin_interfaces/Time field and
    ``auto`` for a std_msgs/Header with the current time (``now`` is a callable -> Time message).
    """
    type_name = _msg_type_name(cls)
    if values in ('now', 'auto') and now is not None and type_name in ('builtin_interfaces/msg/Time',
                                                                       'std_msgs/msg/Header'):
        stamp = now()
        if type_name == 'builtin_interfaces/msg/Time':
            return stamp
        return cls(stamp=stamp)
    msg = cls()
    if values is None:
        return msg
    if not isinstance(values, dict):
        where = f"field '{path}' ({type_name})" if path else f'a {type_name} message'
        raise CliError(f'Failed to populate {where}: expected a YAML dictionary, got {values!r}')
    fields = list(cls.get_fields_and_field_types())
    slots = dict(zip(fields, cls.SLOT_TYPES))
    for key, value in values.items():
        field_path = f'{path}.{key}' if path else str(key)
        if key not in slots:
            raise CliError(f"Failed to populate field '{field_path}': {type_name} has no field '{key}' "
                           f"(fields: {', '.join(fields) or 'none'})")
        converted = _field_value(slots[key], value, field_path, now)
        try:
            setattr(msg, key, converted)
        except (AssertionError, TypeError, ValueError) as err:
            raise CliError(f"Failed to populate field '{field_path}': {err}") from None
    return msg
