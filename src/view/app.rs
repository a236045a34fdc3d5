//! The winit application: the window, its surface, and one frame per redraw.
//!
//! [`Viewer`] owns what lives as long as the event loop (the session, the
//! camera, the settings); [`Gpu`] what exists only while there is a window
//! (surface, device, renderer, egui). The window is created in `resumed`, as
//! winit 0.30 requires, and everything that can fail there or later ends the
//! loop with a [`ViewError`] that [`run`] returns.
//!
//! Surface states: `Outdated` and `Suboptimal` reconfigure to the window's
//! size, `Lost` recreates the surface, `Timeout` and `Occluded` skip the
//! present; a zero-sized (minimised) window draws nothing until it is
//! resized. A surface that cannot be recreated or validated, a lost device
//! and any wgpu error outside the renderer's error scopes end the loop with
//! an error (wgpu's default handler would panic). GPU timestamps are read
//! back deferred, a frame or more late, so no frame waits for the GPU to
//! report its own time. A scripted run renders at its fixed size whatever the window's,
//! so its screenshot has the size that was asked for.

use super::controls::FlyControls;
use super::hud::{self, FpsCounter, HudInfo};
use super::settings::Settings;
use super::tools::Tools;
use super::{fonts, ViewError, ViewerOptions};
use crate::camera::{Camera, CameraPath};
use crate::render::{FrameParams, RenderContext, Renderer};
use crate::shading::{ShadeParams, Shading, ShadingPass};
use crate::stream::pick::pick_in_frame;
use crate::stream::{FrameStats, Session};
use crate::survey::geojson::SurveyFile;
use glam::DVec3;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use winit::application::ApplicationHandler;
use winit::dpi::PhysicalSize;
use winit::event::{ElementState, KeyEvent, MouseButton, MouseScrollDelta, StartCause, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::keyboard::{KeyCode, PhysicalKey};
use winit::window::{Window, WindowId};

/// Runs the event loop until the window closes or the script ends.
pub fn run(session: Session, options: ViewerOptions, survey: Option<SurveyFile>) -> Result<(), ViewError> {
    #[allow(unused_mut)]
    let mut builder = EventLoop::builder();
    // Tests call the viewer from a harness thread; X11 and Wayland allow that.
    #[cfg(all(
        unix,
        not(target_vendor = "apple"),
        not(target_os = "android"),
        not(target_os = "emscripten"),
        not(target_os = "redox")
    ))]
    winit::platform::x11::EventLoopBuilderExtX11::with_any_thread(&mut builder, true);
    let event_loop = builder.build().map_err(|e| ViewError::DisplayUnreachable {
        display: ["WAYLAND_DISPLAY", "DISPLAY"]
            .iter()
            .filter_map(|v| std::env::var(v).ok().filter(|s| !s.is_empty()))
            .next()
            .unwrap_or_default(),
        reason: super::os_reason(&e),
    })?;
    // The display handle lets the GL backend (EGL) make window surfaces too.
    let display = Box::new(event_loop.owned_display_handle());
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_with_display_handle_from_env(display));
    let mut viewer = Viewer::new(session, options, instance, survey);
    event_loop.run_app(&mut viewer)?;
    match viewer.error.take() {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

/// A scripted run: frames along a camera path, then clicks, then a screenshot.
struct Script {
    path: CameraPath,
    frames: usize,
    done: usize,
    screenshot: Option<PathBuf>,
    /// Replayed on the last frame, through the same handler as a user's clicks.
    clicks: Vec<(u32, u32)>,
}

impl Script {
    /// The next frame's camera, and whether it is the last frame.
    fn next(&mut self) -> (Camera, bool) {
        let t = if self.frames <= 1 { 1.0 } else { self.done as f64 / (self.frames - 1) as f64 };
        self.done += 1;
        (self.path.sample(t), self.done >= self.frames)
    }
}

/// What exists only while there is a window.
struct Gpu {
    window: Arc<Window>,
    surface: wgpu::Surface<'static>,
    config: wgpu::SurfaceConfiguration,
    ctx: RenderContext,
    adapter: String,
    renderer: Renderer,
    /// Shades the renderer's G-buffer; `shaded` says whether this frame used it.
    shading: ShadingPass,
    shaded: bool,
    egui_ctx: egui::Context,
    egui_state: egui_winit::State,
    egui_renderer: egui_wgpu::Renderer,
    /// The first device loss or uncaptured wgpu error, set from wgpu's callbacks.
    fault: Arc<Mutex<Option<String>>>,
}

/// The application: state that outlives the window.
struct Viewer {
    instance: wgpu::Instance,
    session: Session,
    size: (u32, u32),
    dataset_name: String,
    camera: Camera,
    controls: FlyControls,
    settings: Settings,
    script: Option<Script>,
    gpu: Option<Gpu>,
    stats: FrameStats,
    /// The shading pass's own GPU ms in the last frame, when measured.
    shade_ms: Option<f64>,
    fps: FpsCounter,
    last_frame: Option<Instant>,
    /// egui asked for a repaint at this time.
    wake_at: Option<Instant>,
    error: Option<ViewError>,
    tools: Tools,
    /// Where the left button went down (a release close by is a click, not a look).
    press: Option<(f64, f64)>,
    cursor: (f64, f64),
    /// A click to pick at, on the next frame (frame pixels).
    click: Option<(u32, u32)>,
    /// The right button is held: drags orbit around the picked point.
    orbiting: bool,
    /// The middle button is held: drags pan.
    panning: bool,
    /// Ctrl is held: the wheel zooms to the cursor.
    ctrl: bool,
    /// The last click, for a double click.
    last_click: Option<(Instant, (u32, u32))>,
    /// A double click to focus on, a Ctrl+wheel to zoom to (frame pixels, notches): on the next frame.
    focus: Option<(u32, u32)>,
    zoom: Option<((u32, u32), f64)>,
    /// The scene's bounds, for preset views and the clip box's steps.
    bounds: (DVec3, DVec3),
}

/// A press and release closer than this (pixels) is a click.
const CLICK_SLOP_PX: f64 = 4.0;
/// Two clicks closer in time than this are a double click.
const DOUBLE_CLICK: Duration = Duration::from_millis(400);

/// What the caller should do after trying to present.
enum Presented {
    Yes,
    /// Skipped; try again on the next redraw.
    Retry,
    /// The surface cannot be presented to: end the loop with this.
    Failed(ViewError),
}

impl Viewer {
    fn new(session: Session, options: ViewerOptions, instance: wgpu::Instance, survey: Option<SurveyFile>) -> Viewer {
        let (lo, hi) = session
            .dataset
            .metadata
            .bounds
            .map(|b| (DVec3::from(b.min), DVec3::from(b.max)))
            .unwrap_or((DVec3::ZERO, DVec3::ONE));
        let scene_size = (hi - lo).length();
        let aspect = f64::from(options.size.0) / f64::from(options.size.1);
        let mut camera = session.framing_camera(options.fov_y_degrees, aspect);
        // Framing puts the near plane just short of the scene; flying into
        // it needs a much closer one (reverse-Z float depth makes that free).
        camera.near = camera.near.min((scene_size * 1e-5).max(1e-3));
        let controls = FlyControls::new(&camera, scene_size);
        let settings = Settings {
            shade: options.shading,
            blend: options.blend,
            fill: options.fill,
            ..Settings::new(&session.options, options.splat, options.point_size)
        };
        let script = options.frames.map(|frames| Script {
            path: options
                .path
                .clone()
                .unwrap_or_else(|| CameraPath { fov: options.fov_y_degrees, ..CameraPath::flythrough(lo, hi) }),
            frames,
            done: 0,
            screenshot: options.screenshot.clone(),
            clicks: options.clicks.clone(),
        });
        let mut tools = Tools::new(&session.dataset, session.options.filter);
        tools.mode = options.tool;
        tools.file = options.measurements.clone();
        if let Some(file) = &survey {
            tools.load(file);
        }
        let dataset_name = session
            .dataset
            .path
            .file_name()
            .map_or_else(|| session.dataset.path.display().to_string(), |n| n.to_string_lossy().into_owned());
        Viewer {
            instance,
            session,
            size: options.size,
            dataset_name,
            camera,
            controls,
            settings,
            script,
            gpu: None,
            stats: FrameStats::default(),
            shade_ms: None,
            fps: FpsCounter::default(),
            last_frame: None,
            wake_at: None,
            error: None,
            tools,
            press: None,
            cursor: (0.0, 0.0),
            click: None,
            orbiting: false,
            panning: false,
            ctrl: false,
            last_click: None,
            focus: None,
            zoom: None,
            bounds: (lo, hi),
        }
    }

    fn fail(&mut self, event_loop: &ActiveEventLoop, error: ViewError) {
        if self.error.is_none() {
            self.error = Some(error);
        }
        event_loop.exit();
    }

    /// Creates the window, the surface, the device on an adapter that can
    /// present to it, the renderer and egui.
    fn open_window(&self, event_loop: &ActiveEventLoop) -> Result<Gpu, ViewError> {
        let (w, h) = self.size;
        let attributes = Window::default_attributes()
            .with_title(format!("pointao — {}", self.dataset_name))
            .with_inner_size(PhysicalSize::new(w, h));
        let window = Arc::new(event_loop.create_window(attributes)?);
        let surface = self.instance.create_surface(window.clone())?;
        let ctx = RenderContext::for_surface(&self.instance, &surface)?;
        let adapter = ctx.describe();
        let fault: Arc<Mutex<Option<String>>> = Arc::default();
        let record = |fault: &Arc<Mutex<Option<String>>>, what: String| {
            let mut f = fault.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
            f.get_or_insert(what.split_whitespace().collect::<Vec<_>>().join(" "));
        };
        let (on_error, on_lost) = (fault.clone(), fault.clone());
        ctx.device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| record(&on_error, e.to_string())));
        ctx.device.set_device_lost_callback(move |reason, message| {
            record(&on_lost, format!("device lost ({reason:?}): {message}"));
        });
        let caps = surface.get_capabilities(&ctx.adapter);
        // egui wants a non-sRGB target; the blit handles either.
        let format = caps
            .formats
            .iter()
            .copied()
            .find(|f| !f.is_srgb())
            .or(caps.formats.first().copied())
            .ok_or_else(|| ViewError::SurfaceUnsupported { adapter: adapter.clone() })?;
        let size = window.inner_size();
        let mut config = surface
            .get_default_config(&ctx.adapter, size.width.max(1), size.height.max(1))
            .ok_or_else(|| ViewError::SurfaceUnsupported { adapter: adapter.clone() })?;
        config.format = format;
        // A script runs as fast as it can; a user gets vsync.
        config.present_mode =
            if self.script.is_some() { wgpu::PresentMode::AutoNoVsync } else { wgpu::PresentMode::AutoVsync };
        if size.width > 0 && size.height > 0 {
            surface.configure(&ctx.device, &config);
        }
        let (rw, rh) = if self.script.is_some() { self.size } else { (config.width, config.height) };
        let mut renderer = Renderer::new(&ctx, rw, rh);
        let mut shading = ShadingPass::new(&ctx, rw, rh);
        renderer.set_gpu_timing_deferred(true);
        shading.set_gpu_timing_deferred(true);

        let egui_ctx = egui::Context::default();
        fonts::install(&egui_ctx);
        let max_texture_side = ctx.device.limits().max_texture_dimension_2d as usize;
        let egui_state = egui_winit::State::new(
            egui_ctx.clone(),
            egui::ViewportId::ROOT,
            &window,
            Some(window.scale_factor() as f32),
            None,
            Some(max_texture_side),
        );
        let egui_renderer = egui_wgpu::Renderer::new(&ctx.device, format, egui_wgpu::RendererOptions::default());
        Ok(Gpu {
            window,
            surface,
            config,
            ctx,
            adapter,
            renderer,
            shading,
            shaded: false,
            egui_ctx,
            egui_state,
            egui_renderer,
            fault,
        })
    }

    fn resized(&mut self, size: PhysicalSize<u32>) {
        let scripted = self.script.is_some();
        let Some(gpu) = self.gpu.as_mut() else { return };
        if size.width == 0 || size.height == 0 {
            return; // minimised: keep the old configuration, draw nothing
        }
        gpu.configure(size);
        if !scripted {
            gpu.renderer.resize(&gpu.ctx, size.width, size.height);
        }
        gpu.window.request_redraw();
    }

    /// A key went down or up (not taken by egui when down).
    fn key(&mut self, event_loop: &ActiveEventLoop, event: &KeyEvent, egui_took_it: bool) {
        let PhysicalKey::Code(code) = event.physical_key else { return };
        if event.state == ElementState::Released {
            self.controls.key(code, false); // always: a stuck key would fly forever
            return;
        }
        if egui_took_it {
            return;
        }
        if code == KeyCode::Escape {
            event_loop.exit();
        } else if !self.controls.key(code, true) && !event.repeat {
            self.settings.apply_key(code);
        }
    }

    /// One frame: move, stream and draw, overlay, present; ends a finished script.
    fn redraw(&mut self, event_loop: &ActiveEventLoop) {
        let Some(gpu) = self.gpu.as_mut() else { return };
        let size = gpu.window.inner_size();
        let visible = size.width > 0 && size.height > 0;
        if !visible && self.script.is_none() {
            return; // minimised: the next Resized brings a redraw
        }
        let now = Instant::now();
        let dt = self.last_frame.map_or(0.0, |t| now.duration_since(t).as_secs_f64());
        self.last_frame = Some(now);

        // 1. move
        let last = match self.script.as_mut() {
            Some(script) => {
                let (camera, last) = script.next();
                self.camera = camera;
                last
            }
            None => {
                self.controls.update(&mut self.camera, dt);
                false
            }
        };

        // 2. stream and draw
        let renderer = &mut gpu.renderer;
        let mut params = FrameParams::new(&self.camera, renderer.width(), renderer.height());
        self.settings.apply(&mut self.session.options, &mut params);
        self.session.options.filter = self.tools.filter();
        params = params.with_filter(&self.session.options.filter, self.camera.eye);
        let stats = if last {
            self.session.converge(&gpu.ctx, renderer, &self.camera, &params)
        } else {
            self.session.frame(&gpu.ctx, renderer, &self.camera, &params, false)
        };
        let shade = ShadeParams { fov_y: params.fov_y, ..self.settings.shade };
        gpu.shaded = shade.shading != Shading::None;
        let shade_ms = stats.and_then(|mut stats| {
            // Deferred timings arrive a frame or more late: keep the last ones meanwhile.
            if stats.gpu_ms.is_none() {
                stats.gpu_ms = self.stats.gpu_ms;
                stats.splat_gpu_ms = self.stats.splat_gpu_ms;
                stats.fill_gpu_ms = self.stats.fill_gpu_ms;
            }
            self.stats = stats;
            if gpu.shaded {
                gpu.shading.run(&gpu.ctx, &gpu.renderer, &shade)
            } else {
                Ok(None)
            }
        });
        // Deferred timings arrive a frame or more late: keep the last one.
        match shade_ms {
            Ok(Some(ms)) => self.shade_ms = Some(ms),
            Ok(None) if !gpu.shaded => self.shade_ms = None,
            Ok(None) => {}
            Err(e) => return self.fail(event_loop, ViewError::Render(e)),
        }
        self.fps.tick(now);

        // Clicks pick from the frame just drawn (a script's, on its converged last frame).
        let mut clicks: Vec<(u32, u32)> = self.click.take().into_iter().collect();
        if last {
            clicks.extend(self.script.as_mut().map(|s| std::mem::take(&mut s.clicks)).unwrap_or_default());
        }
        for pixel in clicks {
            match pick_in_frame::<ViewError>(&self.session, &gpu.ctx, &gpu.renderer, &self.camera, &params, pixel, 0) {
                Ok(picked) => self.tools.clicked(picked),
                Err(e) => return self.fail(event_loop, e),
            }
        }
        // A double click flies half way to the point and looks at it; Ctrl+wheel zooms to the point under the cursor.
        let moves = self.focus.take().map(|p| (p, None)).into_iter().chain(self.zoom.take().map(|(p, l)| (p, Some(l))));
        for (pixel, lines) in moves.collect::<Vec<_>>() {
            let picked = match pick_in_frame::<ViewError>(
                &self.session,
                &gpu.ctx,
                &gpu.renderer,
                &self.camera,
                &params,
                pixel,
                0,
            ) {
                Ok(picked) => picked,
                Err(e) => return self.fail(event_loop, e),
            };
            let Some(p) = picked else { continue };
            let at = DVec3::new(p.point.x, p.point.y, p.point.z);
            // A focus goes half way: the notches whose 0.8ⁿ is ½.
            let half_way = std::f64::consts::LN_2 / -(0.8f64.ln());
            self.controls.zoom_to(&mut self.camera, at, lines.unwrap_or(half_way));
            if lines.is_none() {
                self.tools.picked = Some(p);
            }
            gpu.window.request_redraw();
        }

        // 3. overlay
        let before = self.settings;
        let info = HudInfo {
            stats: &self.stats,
            fps: self.fps.fps(),
            gpu_memory: self.session.gpu_memory(),
            compute_bytes: gpu.renderer.compute_bytes(),
            adapter: &gpu.adapter,
            color_in_effect: self.session.color().mode,
            legend: self.session.legend(),
            scripted: self.script.as_ref().map(|s| (s.done, s.frames)),
            shade_ms: self.shade_ms,
        };
        let input = gpu.egui_state.take_egui_input(&gpu.window);
        let settings = &mut self.settings;
        let tools = &mut self.tools;
        let (camera, bounds) = (&self.camera, self.bounds);
        let size = (gpu.renderer.width(), gpu.renderer.height());
        let mut new_camera = None;
        let output = gpu.egui_ctx.run_ui(input, |ui| {
            hud::show(ui, settings, &info);
            let ctx = ui.ctx().clone();
            egui::Window::new("Tools").default_pos([8.0, 260.0]).default_width(260.0).show(&ctx, |ui| {
                new_camera = tools.ui(ui, camera, bounds);
            });
            if tools.profile.is_some() {
                egui::Window::new("Profile").default_pos([300.0, 500.0]).default_width(640.0).show(&ctx, |ui| {
                    tools.profile_ui(ui);
                });
            }
            let painter =
                ctx.layer_painter(egui::LayerId::new(egui::Order::Background, egui::Id::unique("pointao-tools")));
            tools.overlay(&painter, camera, size, ctx.pixels_per_point());
        });
        if let Some(c) = new_camera {
            self.camera = c;
            self.controls.sync(&self.camera);
        }
        gpu.egui_state.handle_platform_output(&gpu.window, output.platform_output);
        let repaint = output.viewport_output.get(&egui::ViewportId::ROOT).map(|v| v.repaint_delay);
        let primitives = gpu.egui_ctx.tessellate(output.shapes, output.pixels_per_point);

        // 4. present
        let presented = gpu.present(&self.instance, &primitives, &output.textures_delta, output.pixels_per_point);

        // 5. what next
        if let Presented::Failed(e) = presented {
            return self.fail(event_loop, e);
        }
        if let Some(detail) = gpu.fault() {
            let adapter = gpu.adapter.clone();
            return self.fail(event_loop, ViewError::GpuFailed { adapter, detail });
        }
        if last {
            if let Err(e) = self.tools.save() {
                return self.fail(event_loop, e.into());
            }
            let screenshot = self.script.as_ref().and_then(|s| s.screenshot.clone());
            if let Some(path) = screenshot {
                let image =
                    if gpu.shaded { gpu.shading.read_shaded(&gpu.ctx) } else { gpu.renderer.read_color(&gpu.ctx) };
                let image = match image {
                    Ok(image) => image,
                    Err(e) => return self.fail(event_loop, ViewError::Render(e)),
                };
                if let Err(source) = image.save_with_format(&path, image::ImageFormat::Png) {
                    return self.fail(event_loop, ViewError::Screenshot { path, source });
                }
            }
            event_loop.exit();
            return;
        }
        let busy = self.script.is_some()
            || self.controls.is_active()
            || !self.stats.complete
            || self.settings != before
            || matches!(presented, Presented::Retry)
            || repaint == Some(Duration::ZERO);
        self.wake_at = None;
        if busy {
            gpu.window.request_redraw();
        } else if let Some(delay) = repaint.filter(|d| *d < Duration::from_secs(3600)) {
            self.wake_at = Some(now + delay);
        }
    }
}

impl Gpu {
    /// The device loss or uncaptured wgpu error recorded so far, if any.
    fn fault(&self) -> Option<String> {
        self.fault.lock().unwrap_or_else(std::sync::PoisonError::into_inner).clone()
    }

    fn configure(&mut self, size: PhysicalSize<u32>) {
        self.config.width = size.width;
        self.config.height = size.height;
        self.surface.configure(&self.ctx.device, &self.config);
    }

    /// Blits the scene to the surface, draws egui over it and presents.
    fn present(
        &mut self,
        instance: &wgpu::Instance,
        primitives: &[egui::ClippedPrimitive],
        textures: &egui::TexturesDelta,
        pixels_per_point: f32,
    ) -> Presented {
        let (device, queue) = (&self.ctx.device, &self.ctx.queue);
        // Texture updates apply even when this frame is not presented: the
        // font atlas is sent once, as a delta.
        for (id, deltas) in &textures.set {
            for delta in deltas {
                self.egui_renderer.update_texture(device, queue, *id, delta);
            }
        }
        let result = self.present_inner(instance, primitives, pixels_per_point);
        for id in &textures.free {
            self.egui_renderer.free_texture(id);
        }
        result
    }

    fn present_inner(
        &mut self,
        instance: &wgpu::Instance,
        primitives: &[egui::ClippedPrimitive],
        pixels_per_point: f32,
    ) -> Presented {
        let size = self.window.inner_size();
        if size.width == 0 || size.height == 0 {
            return Presented::Yes; // minimised (scripted runs draw on)
        }
        let (frame, suboptimal) = match self.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(frame) => (frame, false),
            wgpu::CurrentSurfaceTexture::Suboptimal(frame) => (frame, true),
            wgpu::CurrentSurfaceTexture::Timeout | wgpu::CurrentSurfaceTexture::Occluded => return Presented::Retry,
            wgpu::CurrentSurfaceTexture::Outdated => {
                self.configure(size);
                return Presented::Retry;
            }
            wgpu::CurrentSurfaceTexture::Lost => {
                match instance.create_surface(self.window.clone()) {
                    Ok(surface) => {
                        self.surface = surface;
                        self.configure(size);
                    }
                    Err(e) => {
                        let detail = format!("the surface was lost and cannot be recreated: {e}");
                        return Presented::Failed(ViewError::PresentFailed { adapter: self.adapter.clone(), detail });
                    }
                }
                return Presented::Retry;
            }
            wgpu::CurrentSurfaceTexture::Validation => {
                let detail = self.fault().unwrap_or_else(|| "the next surface texture failed validation".into());
                return Presented::Failed(ViewError::PresentFailed { adapter: self.adapter.clone(), detail });
            }
        };
        let view = frame
            .texture
            .create_view(&wgpu::TextureViewDescriptor { label: Some("viewer surface"), ..Default::default() });
        if self.shaded {
            self.shading.blit_to(&self.ctx, &view, self.config.format);
        } else {
            self.renderer.blit_to(&self.ctx, &view, self.config.format);
        }

        let (device, queue) = (&self.ctx.device, &self.ctx.queue);
        let screen =
            egui_wgpu::ScreenDescriptor { size_in_pixels: [self.config.width, self.config.height], pixels_per_point };
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("egui") });
        let mut commands = self.egui_renderer.update_buffers(device, queue, &mut encoder, primitives, &screen);
        {
            let pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("egui overlay"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations { load: wgpu::LoadOp::Load, store: wgpu::StoreOp::Store },
                })],
                ..Default::default()
            });
            self.egui_renderer.render(&mut pass.forget_lifetime(), primitives, &screen);
        }
        commands.push(encoder.finish());
        queue.submit(commands);
        queue.present(frame);
        if suboptimal {
            self.configure(size);
        }
        Presented::Yes
    }
}

impl ApplicationHandler for Viewer {
    fn new_events(&mut self, _event_loop: &ActiveEventLoop, cause: StartCause) {
        if let (StartCause::ResumeTimeReached { .. }, Some(gpu)) = (cause, &self.gpu) {
            self.wake_at = None;
            gpu.window.request_redraw();
        }
    }

    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.gpu.is_some() {
            return;
        }
        match self.open_window(event_loop) {
            Ok(gpu) => {
                gpu.window.request_redraw();
                self.gpu = Some(gpu);
            }
            Err(e) => self.fail(event_loop, e),
        }
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        let scripted = self.script.is_some();
        let Some(gpu) = self.gpu.as_mut() else { return };
        let response = gpu.egui_state.on_window_event(&gpu.window, &event);
        // egui asks for a repaint after every event, this one included.
        if response.repaint && event != WindowEvent::RedrawRequested {
            gpu.window.request_redraw();
        }
        let over_egui = gpu.egui_ctx.is_pointer_over_egui() || gpu.egui_ctx.egui_wants_pointer_input();
        let window = gpu.window.clone();
        match event {
            WindowEvent::CloseRequested => event_loop.exit(),
            WindowEvent::Resized(size) => self.resized(size),
            WindowEvent::RedrawRequested => self.redraw(event_loop),
            // A script takes no input: its frames must not depend on the user.
            _ if scripted => {}
            WindowEvent::Focused(false) => self.controls.release_all(),
            WindowEvent::KeyboardInput { event, .. } => {
                self.key(event_loop, &event, response.consumed);
                window.request_redraw();
            }
            WindowEvent::MouseInput { state, button: MouseButton::Right, .. } => {
                self.orbiting = state == ElementState::Pressed && !response.consumed && !over_egui;
            }
            WindowEvent::MouseInput { state, button: MouseButton::Middle, .. } => {
                self.panning = state == ElementState::Pressed && !response.consumed && !over_egui;
            }
            WindowEvent::ModifiersChanged(m) => self.ctrl = m.state().control_key(),
            WindowEvent::MouseInput { state, button: MouseButton::Left, .. } => match state {
                ElementState::Pressed if !response.consumed && !over_egui => {
                    self.controls.mouse_button(true);
                    self.press = Some(self.cursor);
                }
                ElementState::Released => {
                    self.controls.mouse_button(false);
                    if let Some((x, y)) = self.press.take() {
                        let (cx, cy) = self.cursor;
                        if (cx - x).hypot(cy - y) < CLICK_SLOP_PX && cx >= 0.0 && cy >= 0.0 {
                            let pixel = (cx as u32, cy as u32);
                            let now = Instant::now();
                            let double = self.last_click.is_some_and(|(t, (lx, ly))| {
                                now.duration_since(t) < DOUBLE_CLICK
                                    && (f64::from(lx) - f64::from(pixel.0)).hypot(f64::from(ly) - f64::from(pixel.1))
                                        < CLICK_SLOP_PX
                            });
                            // The first click of a double click has picked already: the second focuses.
                            if double {
                                self.focus = Some(pixel);
                                self.last_click = None;
                            } else {
                                self.click = Some(pixel);
                                self.last_click = Some((now, pixel));
                            }
                            window.request_redraw();
                        }
                    }
                }
                ElementState::Pressed => {}
            },
            WindowEvent::CursorMoved { position, .. } => {
                let (px, py) = self.cursor;
                self.cursor = (position.x, position.y);
                match (self.orbiting, self.tools.picked.as_ref()) {
                    _ if self.panning => {
                        let height = window.inner_size().height;
                        self.controls.pan(&mut self.camera, (position.x - px, position.y - py), height);
                        window.request_redraw();
                    }
                    (true, Some(p)) => {
                        let centre = DVec3::new(p.point.x, p.point.y, p.point.z);
                        self.controls.orbit(&mut self.camera, centre, (position.x - px, position.y - py));
                        window.request_redraw();
                    }
                    _ => {
                        self.controls.cursor_moved(position.x, position.y);
                        if self.controls.is_active() {
                            window.request_redraw();
                        }
                    }
                }
            }
            WindowEvent::MouseWheel { delta, .. } if !response.consumed && !over_egui => {
                let lines = match delta {
                    MouseScrollDelta::LineDelta(_, y) => f64::from(y),
                    MouseScrollDelta::PixelDelta(p) => p.y / 40.0,
                };
                if self.ctrl {
                    let (x, y) = self.cursor;
                    self.zoom = Some(((x.max(0.0) as u32, y.max(0.0) as u32), lines));
                } else {
                    self.controls.wheel(lines);
                }
                window.request_redraw();
            }
            _ => {}
        }
    }

    fn about_to_wait(&mut self, event_loop: &ActiveEventLoop) {
        event_loop.set_control_flow(match self.wake_at {
            Some(t) => ControlFlow::WaitUntil(t),
            None => ControlFlow::Wait,
        });
    }

    fn exiting(&mut self, _event_loop: &ActiveEventLoop) {
        // The surface goes before the window it draws to.
        self.gpu = None;
    }
}
