"""Scene text format, version 1 (SPEC section 1).  PLACEHOLDER: being written."""


def load_scene(path):
    raise NotImplementedError


def write_scene(scene, path):
    raise NotImplementedError
