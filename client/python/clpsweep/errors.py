"""The exception raised for every failed call to the coordinator."""


class ClpsweepError(Exception):
    """A gRPC call failed.

    ``code`` is the ``grpc.StatusCode`` (e.g. ``grpc.StatusCode.NOT_FOUND``),
    ``code_name`` its name (``"NOT_FOUND"``), ``message`` the server's text and
    ``server`` the address called.
    """

    def __init__(self, code, message, server=None):
        self.code = code
        self.code_name = getattr(code, "name", str(code))
        self.message = message
        self.server = server
        super().__init__(f"{self.code_name}: {message}")
