//! A V4L2 camera through `nokhwa` (cargo feature `camera`; its build needs libclang, Debian
//! `libclang-dev`): each capture grabs frames from the open stream, drops the first
//! `discard_frames` (taken before the display changed, still in the driver's queue), decodes the
//! next to 8-bit RGB (or grey) and writes it atomically (temporary file, fsync, rename) as PNG,
//! TIFF or JPEG, chosen by the destination's extension.

use std::path::{Path, PathBuf};

use nokhwa::pixel_format::{LumaFormat, RgbFormat};
use nokhwa::utils::{CameraIndex, FrameFormat, RequestedFormat, RequestedFormatType, Resolution};

use crate::error::{Error, Result};
use crate::session::devices::Camera;
use crate::session::FrameEntry;

/// A decoded frame: (width, height, channels, pixels).
type Frame = (u32, u32, u8, Vec<u8>);

/// An open V4L2 camera with its stream running. `nokhwa::Camera` is not `Send`, so it lives on a
/// thread of its own and this handle asks that thread for frames.
pub struct NokhwaCamera {
    requests: Option<crossbeam_channel::Sender<()>>,
    frames: crossbeam_channel::Receiver<Result<Frame>>,
    thread: Option<std::thread::JoinHandle<()>>,
    device: String,
}

impl std::fmt::Debug for NokhwaCamera {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NokhwaCamera").field("device", &self.device).finish()
    }
}

/// The camera index of `device`: "N" or "/dev/videoN".
fn index_of(device: &str) -> Result<u32> {
    let digits = device.strip_prefix("/dev/video").unwrap_or(device);
    digits.parse::<u32>().map_err(|_| Error::Device {
        device: format!("camera {device}"),
        message: "expected a camera index (\"0\") or a V4L2 device path (\"/dev/video0\")".into(),
    })
}

fn failure(path: &str, what: &str, e: &dyn std::fmt::Display) -> Error {
    Error::Device { device: format!("camera {path}"), message: format!("{what}: {e}") }
}

/// Opens the camera and starts its stream (on the camera's own thread).
fn open_stream(path: &str, index: u32, resolution: Option<[u32; 2]>) -> Result<nokhwa::Camera> {
    let kind = match resolution {
        Some([w, h]) => RequestedFormatType::HighestResolution(Resolution::new(w, h)),
        None => RequestedFormatType::AbsoluteHighestResolution,
    };
    let mut camera = nokhwa::Camera::new(CameraIndex::Index(index), RequestedFormat::new::<RgbFormat>(kind)).map_err(|e| failure(path, "cannot open", &e))?;
    camera.open_stream().map_err(|e| failure(path, "cannot start streaming", &e))?;
    Ok(camera)
}

/// Grabs one frame after dropping `discard` stale ones, decoded to 8 bits.
fn grab(camera: &mut nokhwa::Camera, path: &str, discard: usize) -> Result<Frame> {
    for _ in 0..discard {
        camera.frame().map_err(|e| failure(path, "grabbing a frame", &e))?;
    }
    let frame = camera.frame().map_err(|e| failure(path, "grabbing a frame", &e))?;
    match frame.source_frame_format() {
        FrameFormat::MJPEG => {
            let img = image::load_from_memory_with_format(frame.buffer(), image::ImageFormat::Jpeg).map_err(|e| failure(path, "decoding the MJPEG frame", &e))?.to_rgb8();
            Ok((img.width(), img.height(), 3, img.into_raw()))
        }
        FrameFormat::GRAY => {
            let img = frame.decode_image::<LumaFormat>().map_err(|e| failure(path, "decoding the frame", &e))?;
            Ok((img.width(), img.height(), 1, img.into_raw()))
        }
        _ => {
            let img = frame.decode_image::<RgbFormat>().map_err(|e| failure(path, "decoding the frame", &e))?;
            Ok((img.width(), img.height(), 3, img.into_raw()))
        }
    }
}

impl NokhwaCamera {
    /// Opens `device` ("0" or "/dev/video0") at `resolution` (None: its largest) and starts its
    /// stream; `discard` frames are dropped before each kept one. A missing or busy device is a
    /// [`Error::Device`] naming it.
    pub fn open(device: &str, resolution: Option<[u32; 2]>, discard: usize) -> Result<NokhwaCamera> {
        let index = index_of(device)?;
        let path = format!("/dev/video{index}");
        if !Path::new(&path).exists() {
            return Err(Error::Device { device: format!("camera {path}"), message: "no such device (is the camera plugged in? `v4l2-ctl --list-devices` lists them)".into() });
        }
        let (req_tx, req_rx) = crossbeam_channel::unbounded::<()>();
        let (frame_tx, frame_rx) = crossbeam_channel::unbounded::<Result<Frame>>();
        let (opened_tx, opened_rx) = crossbeam_channel::bounded::<Result<()>>(1);
        let thread_path = path.clone();
        let thread = std::thread::Builder::new()
            .name("penumbra-camera".into())
            .spawn(move || {
                let mut camera = match open_stream(&thread_path, index, resolution) {
                    Ok(c) => {
                        let _ = opened_tx.send(Ok(()));
                        c
                    }
                    Err(e) => {
                        let _ = opened_tx.send(Err(e));
                        return;
                    }
                };
                for () in req_rx.iter() {
                    if frame_tx.send(grab(&mut camera, &thread_path, discard)).is_err() {
                        break;
                    }
                }
                let _ = camera.stop_stream();
            })
            .map_err(|e| Error::io(&path, "starting the camera thread", e))?;
        let stopped = || failure(&path, "the camera thread", &"stopped unexpectedly");
        opened_rx.recv().map_err(|_| stopped())??;
        Ok(NokhwaCamera { requests: Some(req_tx), frames: frame_rx, thread: Some(thread), device: path })
    }

    /// Asks the camera thread for one frame.
    fn grab(&mut self) -> Result<Frame> {
        let stopped = || failure(&self.device, "the camera thread", &"stopped unexpectedly");
        self.requests.as_ref().ok_or_else(stopped)?.send(()).map_err(|_| stopped())?;
        self.frames.recv().map_err(|_| stopped())?
    }
}

impl Drop for NokhwaCamera {
    fn drop(&mut self) {
        // Closing the request channel ends the thread's loop, which stops the stream.
        self.requests = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Camera for NokhwaCamera {
    fn capture(&mut self, entry: &FrameEntry, dest: &Path) -> Result<()> {
        let format = match image::ImageFormat::from_path(dest) {
            Ok(f @ (image::ImageFormat::Png | image::ImageFormat::Tiff | image::ImageFormat::Jpeg)) => f,
            _ => {
                return Err(Error::Device {
                    device: format!("camera {}", self.device),
                    message: format!("frame {} must be named .png, .tif or .jpg (8-bit frames from a V4L2 camera)", entry.file.display()),
                });
            }
        };
        let (w, h, channels, pixels) = self.grab()?;
        let colour = if channels == 1 { image::ExtendedColorType::L8 } else { image::ExtendedColorType::Rgb8 };
        let name = dest.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let ext = dest.extension().map(|e| e.to_string_lossy().into_owned()).unwrap_or_default();
        let tmp: PathBuf = dest.with_file_name(format!(".part-{name}.{ext}"));
        image::save_buffer_with_format(&tmp, &pixels, w, h, colour, format).map_err(|e| Error::bad_array(&tmp, format!("writing the camera frame: {e}")))?;
        std::fs::File::open(&tmp).and_then(|f| f.sync_all()).map_err(|e| Error::io(&tmp, "syncing the camera frame", e))?;
        std::fs::rename(&tmp, dest).map_err(|e| Error::io(dest, "moving the camera frame into place", e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_device_is_an_error_naming_it() {
        let err = NokhwaCamera::open("/dev/video97", None, 0).unwrap_err().to_string();
        assert!(err.contains("/dev/video97"), "{err}");
        let err = NokhwaCamera::open("webcam", None, 0).unwrap_err().to_string();
        assert!(err.contains("camera webcam"), "{err}");
    }
}
