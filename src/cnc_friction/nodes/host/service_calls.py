"""
Calls of other nodes' services from a node that must never block.

Asynchronous, with a deadline per attempt, retried, and a client renewed when its last
call got no answer.
"""
from __future__ import annotations

from collections.abc import Callable
import math
import time

from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters, SetParameters, SetParametersAtomically
from rclpy.parameter import parameter_value_to_python

from .. import SLAVE
from ..params.ros_params import parameter, python_value

_PARAMETER_SETS = (SetParameters.Request, SetParametersAtomically.Request)


class ServiceCall:
    """
    One asynchronous service call of another node, with a deadline per attempt.

    Retried when no answer comes: the first answers to a client that was just created can be
    lost while the server has not yet discovered its response reader ("failed to send
    response"). Every call made this way may be repeated (parameter sets and gets, a reset);
    only the answer to the latest attempt counts: a late one to an earlier reset names a
    sample that has passed.
    """

    ATTEMPTS = 3

    def __init__(self, client, request, then, fail, timeout_s: float):
        self.client = client
        self.request = request
        self.then = then
        self.fail = fail
        self.timeout_s = timeout_s / self.ATTEMPTS
        self.attempts = 0
        self.done = False
        self.silent = False              # gave up: no attempt was answered
        self.deadline = math.inf

    def send(self) -> None:
        self.attempts += 1
        self.deadline = time.monotonic() + self.timeout_s
        attempt = self.attempts
        self.client.call_async(self.request).add_done_callback(
            lambda f: self._answered(f, attempt))

    def _answered(self, future, attempt: int) -> None:
        if self.done or attempt != self.attempts:
            return   # an earlier attempt's late answer, or after giving up
        self.done = True
        try:
            response = future.result()
        except Exception as exc:   # the answer could not be read
            self.fail(f'{self.client.srv_name}: {exc}')
            return
        self.then(response)

    def supersede(self, reason: str) -> None:
        """
        No more attempts: a later call makes this one moot.

        Its attempts already sent reach the server before the later call's, in the order they were
        sent.
        """
        if not self.done:
            self.done = True
            self.fail(reason)

    def check(self, now: float) -> None:
        if self.done or now < self.deadline:
            return
        if self.attempts < self.ATTEMPTS:
            self.send()
            return
        self.done = self.silent = True
        self.fail(f'no answer from {self.client.srv_name} ({self.attempts} attempts in '
                  f'{self.timeout_s * self.attempts:.3g} s)')


class ServiceCalls:
    """The node's service calls in flight (``ServiceCall``), checked by its watchdog."""

    def __init__(self):
        self._calls: list[ServiceCall] = []
        self._deaf: set = set()          # clients whose last ended call got no answer

    def start(self, call: ServiceCall, supersede: bool = False) -> None:
        """
        Send ``call``.

        supersede (parameter sets): the newest call to a server wins; an earlier one still retried
        (a restore after a learning that lost its slave, say) would otherwise land on a restarted
        node after this one.
        """
        if supersede:
            for other in self._calls:
                if other.client is call.client:
                    other.supersede(f'superseded by a later call of {call.client.srv_name}')
        self._calls.append(call)
        call.send()

    def check(self, now: float) -> list:
        """
        Retry or give up what is due; return the clients to renew.

        Those whose last call that ended got no answer at all, once no call in flight uses them.
        """
        for call in list(self._calls):
            call.check(now)
        for call in self._calls:
            if call.done and call.silent:
                self._deaf.add(call.client)
            elif call.done:
                self._deaf.discard(call.client)
        self._calls = [c for c in self._calls if not c.done]
        renew = self._deaf - {c.client for c in self._calls}
        self._deaf -= renew
        return list(renew)

    def __len__(self) -> int:
        return len(self._calls)


class ServiceClients:
    """
    The clients of other nodes' services a node calls, by name, and its calls in flight.

    By name, so that one can be renewed; calls are asynchronous, with retries (ServiceCall).
    The deadline of a call is ``timeout_s()``, read at each call: the node's parameter.
    """

    def __init__(self, node, specs: dict, live: Callable[[Callable], Callable],
                 timeout_s: Callable[[], float]):
        self._node = node
        self._specs = dict(specs)        # name -> (service type, service name)
        self._live = live                # the node's guard against calls after destruction
        self._timeout_s = timeout_s
        self._calls = ServiceCalls()
        self._clients = {name: node.create_client(srv_type, service)
                         for name, (srv_type, service) in self._specs.items()}

    def ready(self, name: str) -> bool:
        return self._clients[name].service_is_ready()

    def peers_ready(self) -> dict[str, bool]:
        """Return, per node called, whether every one of its services called is ready."""
        peers: dict[str, bool] = {}
        for name, (_, service) in self._specs.items():
            peer = service.split('/')[0]
            peers[peer] = peers.get(peer, True) and self.ready(name)
        return peers

    def unavailable(self, *names: str) -> str | None:
        """Return why the first of the named services cannot be called, or None."""
        for name in names:
            if not self.ready(name):
                return f'service {self._clients[name].srv_name} is not available'
        return None

    def check(self, now: float) -> None:
        """Retry or give up the calls that are due; renew the clients that got no answer."""
        for client in self._calls.check(now):
            self._renew(client)

    def _renew(self, client) -> None:
        """
        Renew the client of a service whose last call got no answer.

        A restarted node has been seen to stay deaf to a client for over a minute (about once in a
        hundred runs of SIGKILL and restart); a new client goes through discovery afresh.
        """
        for name, (srv_type, service) in self._specs.items():
            if self._clients[name] is client:
                self._node.destroy_client(client)
                self._clients[name] = self._node.create_client(srv_type, service)
                self._node.get_logger().info(f'no answer from {client.srv_name}: client renewed')
                return

    def call(self, name: str, request, then: Callable, fail: Callable[[str], None]) -> None:
        """
        Call the named service with retries; then(response) or fail(reason), once.

        A parameter set supersedes one still retried (ServiceCalls.start).
        """
        self._calls.start(ServiceCall(self._clients[name], request, self._live(then),
                                      self._live(fail), self._timeout_s()),
                          supersede=isinstance(request, _PARAMETER_SETS))

    def set_slave_parameters(self, values: dict,
                             on_done: Callable[[bool, str], None] | None = None,
                             on_lost: Callable[[str], None] | None = None) -> str | None:
        """
        Set parameters of the slave in one atomic set, asynchronously.

        E.g. a trial's pulse functions, from ros_params.pulse_function_values, and
        compensation.mode; ``on_done(successful, reason)``; with ``on_lost``, a set the slave never
        answered goes there instead. None when sent, else the reason not.
        """
        if not self.ready('slave_atomic'):
            return f'service {SLAVE}/set_parameters_atomically is not available'
        request = SetParametersAtomically.Request(
            parameters=[parameter(n, v).to_parameter_msg() for n, v in values.items()])
        report = on_done if on_done is not None else (lambda ok, reason: None)
        self.call('slave_atomic', request,
                  lambda r: report(bool(r.result.successful), r.result.reason),
                  on_lost if on_lost is not None else (lambda reason: report(False, reason)))
        return None

    def get_parameters(self, name: str, names,
                       on_done: Callable[[dict | None, str], None]) -> str | None:
        """Asynchronous get_parameters of another node: on_done(values or None, reason)."""
        client = self._clients[name]
        if not client.service_is_ready():
            return f'service {client.srv_name} is not available'
        names = list(names)

        def got(response):
            try:
                out = {n: (None if v.type == ParameterType.PARAMETER_NOT_SET
                           else python_value(parameter_value_to_python(v)))
                       for n, v in zip(names, response.values)}
            except Exception as exc:   # not values we can read
                on_done(None, f'{client.srv_name}: {exc}')
                return
            on_done(out, '')

        self.call(name, GetParameters.Request(names=names), got,
                  lambda reason: on_done(None, reason))
        return None
