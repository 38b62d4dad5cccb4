#!/usr/bin/python3
"""A real RTSP server for the tests: GStreamer's gst-rtsp-server (Debian's
gir1.2-gst-rtsp-server-1.0, driven through python3-gi, which installs for
/usr/bin/python3). Serves a live test picture (a moving ball on a
changing background), encoded as H.264 or as JPEG, at rtsp://127.0.0.1:PORT/MOUNT
to any number of clients, with RTCP sender reports (the stream's own
clock). Or, with the codec "file:PATH", an MJPEG AVI file's frames as they
are, as RTP/JPEG at the file's own rate (a camera playing a rendered
departure), from its start for each client. With "once" after FPS, a
file is played once: when it has been sent to its end the server exits,
as a camera whose departure is over (no client is shown it again).

usage: rtsp_server.py PORT MOUNT h264|mjpeg|file:PATH WIDTH HEIGHT FPS [once]
"""
import sys

import gi

gi.require_version("Gst", "1.0")
gi.require_version("GstRtspServer", "1.0")
from gi.repository import GLib, Gst, GstRtspServer  # noqa: E402


def main():
    port, mount, codec, width, height, fps = sys.argv[1:7]
    once = sys.argv[7:8] == ["once"]
    if once and not codec.startswith("file:"):
        sys.exit("once is for file:PATH only")
    Gst.init(None)
    loop = GLib.MainLoop()
    source = (
        f"videotestsrc is-live=true pattern=ball background-color=0xff405060 "
        f"! video/x-raw,width={width},height={height},framerate={fps}/1"
    )
    if codec.startswith("file:"):
        # Decoded and encoded again as 4:2:0 (RTP/JPEG carries 4:2:0 and
        # 4:2:2 only), paced by the pipeline clock at the file's frame rate
        # (WIDTH, HEIGHT, FPS are the file's).
        source = f"filesrc location={codec[5:]} ! avidemux ! jpegdec ! videoconvert"
        encode = (
            "video/x-raw,format=I420 ! jpegenc quality=90 ! rtpjpegpay name=pay0 pt=26"
        )
    elif codec == "h264":
        encode = (
            "x264enc tune=zerolatency speed-preset=ultrafast key-int-max=15 "
            "! rtph264pay name=pay0 pt=96 config-interval=1"
        )
    elif codec == "mjpeg":
        # RTP/JPEG (RFC 2435) carries 4:2:0 and 4:2:2 only.
        encode = (
            "videoconvert ! video/x-raw,format=I420 ! jpegenc quality=85 "
            "! rtpjpegpay name=pay0 pt=26"
        )
    else:
        sys.exit(f"unknown codec {codec}")
    factory = GstRtspServer.RTSPMediaFactory()
    factory.set_launch(f"( {source} ! {encode} )")
    # A file is played from its start for each client; a test picture is
    # one live stream for all.
    factory.set_shared(not codec.startswith("file:"))
    if once:
        # The file's end reaching the payloader: the clip is over; quit
        # once its last packets are out.
        def at_end(pad, info):
            if info.get_event().type == Gst.EventType.EOS:
                print("the file has been played: exiting", flush=True)
                GLib.timeout_add(300, loop.quit)
            return Gst.PadProbeReturn.OK

        def configure(factory, media):
            pad = media.get_element().get_by_name("pay0").get_static_pad("src")
            pad.add_probe(Gst.PadProbeType.EVENT_DOWNSTREAM, at_end)

        factory.connect("media-configure", configure)
    server = GstRtspServer.RTSPServer()
    server.set_address("127.0.0.1")
    server.set_service(port)
    server.get_mount_points().add_factory("/" + mount, factory)
    if server.attach(None) == 0:
        sys.exit(f"cannot listen on port {port}")
    print(f"serving rtsp://127.0.0.1:{port}/{mount} ({codec})", flush=True)
    loop.run()


if __name__ == "__main__":
    main()
