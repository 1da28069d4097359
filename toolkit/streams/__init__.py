"""Live streams: the toolkit's interfaces between a lab's sensors and its prosthesis, over Lab
Streaming Layer (LSL).

Owns :mod:`~toolkit.streams.lsl` (loading pylsl with the machine-only configuration, finding and
describing streams), :mod:`~toolkit.streams.layout` (which log columns go on which stream, and the
button a log's ``enable`` implies), :mod:`~toolkit.streams.publish` (recorded logs published in
real time: ``synergy stream``), :mod:`~toolkit.streams.inputs` (input streams aligned on the
pacing stream's timestamps), :mod:`~toolkit.streams.markers` (the trial marker stream),
:mod:`~toolkit.streams.drive` (an interface as the loop steps it: TS, JS, EP),
:mod:`~toolkit.streams.general` (the general frame-Jacobian synergy on joint-angle channels),
:mod:`~toolkit.streams.online` (an interface stepped on live streams: ``synergy online``) and
:mod:`~toolkit.streams.session` (the session written as VRProEP logs).

May import: :mod:`toolkit.synergy`, :mod:`toolkit.recordings` and the layers below them.
"""
