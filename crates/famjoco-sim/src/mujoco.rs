//! MuJoCo 2.2 through bindgen. This is the only module with `unsafe` code.
//!
//! - [`Model`] owns an `mjModel*` (shared read-only between threads once compiled).
//! - [`Data`] owns an `mjData*`; one per thread, never shared.
//! - [`load_xml`] compiles MJCF from a string through MuJoCo's virtual file system
//!   (no temporary files) and turns the compiler's message into [`MjError::Compile`].
//! - MuJoCo's default error handler prints and waits on stdin; [`install_handlers`]
//!   replaces it (and the warning handler, which would write `MUJOCO_LOG.TXT`).

use std::ffi::{c_char, c_int, CStr, CString};
use std::ptr::NonNull;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, Once};

#[allow(
    non_camel_case_types,
    non_snake_case,
    non_upper_case_globals,
    dead_code,
    unused_imports,
    clippy::all
)]
mod sys {
    include!(concat!(env!("OUT_DIR"), "/mujoco_bindings.rs"));
}

/// Number of MuJoCo warning kinds (`mjNWARNING`).
pub const NWARNING: usize = sys::mjNWARNING as usize;
/// Names of the warning kinds, in `mjtWarning` order.
pub const WARNING_NAMES: [&str; NWARNING] = [
    "inertia",
    "contact_full",
    "constraint_full",
    "vgeom_full",
    "bad_qpos",
    "bad_qvel",
    "bad_qacc",
    "bad_ctrl",
];

/// Geom types as MuJoCo numbers them (`mjtGeom`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum GeomType {
    Plane,
    Hfield,
    Sphere,
    Capsule,
    Ellipsoid,
    Cylinder,
    Box,
    Mesh,
}

/// Object kinds for name lookup.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Obj {
    Body,
    Joint,
    Geom,
    Actuator,
}

impl Obj {
    fn mj_type(self) -> c_int {
        (match self {
            Obj::Body => sys::mjOBJ_BODY,
            Obj::Joint => sys::mjOBJ_JOINT,
            Obj::Geom => sys::mjOBJ_GEOM,
            Obj::Actuator => sys::mjOBJ_ACTUATOR,
        }) as c_int
    }
}

#[derive(Debug, thiserror::Error)]
pub enum MjError {
    #[error("MuJoCo rejected the model: {0}")]
    Compile(String),
    #[error("MuJoCo virtual file system: {0}")]
    Vfs(String),
    #[error("MuJoCo could not allocate mjData for the model")]
    Alloc,
}

/// Warnings raised through MuJoCo's warning handler since start (all threads).
static HANDLER_WARNINGS: AtomicU64 = AtomicU64::new(0);
/// `mj_loadXML` uses global parser state: loads are serialized.
static LOAD_LOCK: Mutex<()> = Mutex::new(());
static HANDLERS: Once = Once::new();

extern "C" fn on_error(msg: *const c_char) {
    // SAFETY: MuJoCo passes a NUL-terminated message that lives for this call.
    let text = unsafe { CStr::from_ptr(msg) }.to_string_lossy();
    // A MuJoCo error is not recoverable (the engine state is undefined after it and we
    // cannot unwind through C): report it clearly and exit instead of hanging on stdin.
    eprintln!("error: MuJoCo engine error: {text}");
    std::process::exit(3);
}

extern "C" fn on_warning(_msg: *const c_char) {
    // Counted, not printed: per-episode counts come from `mjData.warning`.
    HANDLER_WARNINGS.fetch_add(1, Ordering::Relaxed);
}

/// Replace MuJoCo's error and warning handlers (idempotent).
pub fn install_handlers() {
    HANDLERS.call_once(|| {
        // SAFETY: the handler pointers are process globals MuJoCo reads on error; we
        // set them once, before any model is loaded, from a single `Once`.
        unsafe {
            sys::mju_user_error = Some(on_error);
            sys::mju_user_warning = Some(on_warning);
        }
    });
}

/// Total warnings MuJoCo reported through its handler in this process.
pub fn handler_warning_count() -> u64 {
    HANDLER_WARNINGS.load(Ordering::Relaxed)
}

/// MuJoCo's version string, e.g. "2.2.2".
pub fn version() -> String {
    // SAFETY: returns a pointer to a static string.
    unsafe { CStr::from_ptr(sys::mj_versionString()) }
        .to_string_lossy()
        .into_owned()
}

/// Owned virtual file system (mjVFS is ~2 MB: kept on the heap).
struct Vfs(Box<sys::mjVFS>);

impl Vfs {
    fn new() -> Self {
        // SAFETY: mjVFS is plain C data for which all-zero is a valid value;
        // mj_defaultVFS then initialises it.
        let mut b: Box<sys::mjVFS> = unsafe { Box::new_zeroed().assume_init() };
        // SAFETY: b points to a valid, writable mjVFS.
        unsafe { sys::mj_defaultVFS(b.as_mut()) };
        Vfs(b)
    }

    fn add(&mut self, name: &CStr, bytes: &[u8]) -> Result<(), MjError> {
        let size = c_int::try_from(bytes.len()).map_err(|_| MjError::Vfs("file too large".into()))?;
        // SAFETY: valid VFS and NUL-terminated name; MuJoCo allocates `size` bytes.
        let rc = unsafe { sys::mj_makeEmptyFileVFS(self.0.as_mut(), name.as_ptr(), size) };
        if rc != 0 {
            return Err(MjError::Vfs(format!("mj_makeEmptyFileVFS returned {rc}")));
        }
        // SAFETY: as above; the index refers to the file just made.
        let idx = unsafe { sys::mj_findFileVFS(self.0.as_ref(), name.as_ptr()) };
        if idx < 0 {
            return Err(MjError::Vfs("file not found after creation".into()));
        }
        let dst = self.0.filedata[idx as usize] as *mut u8;
        // SAFETY: MuJoCo allocated exactly `bytes.len()` bytes at `dst`; regions are disjoint.
        unsafe { std::ptr::copy_nonoverlapping(bytes.as_ptr(), dst, bytes.len()) };
        Ok(())
    }
}

impl Drop for Vfs {
    fn drop(&mut self) {
        // SAFETY: frees the buffers MuJoCo allocated for this VFS; called once.
        unsafe { sys::mj_deleteVFS(self.0.as_mut()) };
    }
}

/// A compiled MuJoCo model. Immutable after load, so it is shared between threads.
pub struct Model {
    ptr: NonNull<sys::mjModel>,
}

// SAFETY: after compilation nothing mutates the mjModel; MuJoCo documents concurrent
// read-only use of one mjModel with one mjData per thread as safe.
unsafe impl Send for Model {}
// SAFETY: see above.
unsafe impl Sync for Model {}

impl Drop for Model {
    fn drop(&mut self) {
        // SAFETY: we own the pointer, returned by mj_loadXML; freed once.
        unsafe { sys::mj_deleteModel(self.ptr.as_ptr()) };
    }
}

/// Compile MJCF text held in memory.
pub fn load_xml(xml: &str) -> Result<Model, MjError> {
    install_handlers();
    let _guard = LOAD_LOCK.lock().unwrap_or_else(|e| e.into_inner());
    let name = CString::new("model.xml").expect("static name");
    let mut vfs = Vfs::new();
    vfs.add(&name, xml.as_bytes())?;
    let mut err = vec![0 as c_char; 1000];
    // SAFETY: valid name, VFS and error buffer of the stated length.
    let raw = unsafe {
        sys::mj_loadXML(name.as_ptr(), vfs.0.as_ref(), err.as_mut_ptr(), err.len() as c_int)
    };
    match NonNull::new(raw) {
        Some(ptr) => Ok(Model { ptr }),
        None => {
            // SAFETY: MuJoCo NUL-terminates the error text within the buffer.
            let msg = unsafe { CStr::from_ptr(err.as_ptr()) }.to_string_lossy();
            Err(MjError::Compile(msg.trim().replace('\n', " ")))
        }
    }
}

macro_rules! slice_field {
    ($(#[$doc:meta])* $name:ident, $field:ident, $ty:ty, $count:ident * $w:expr) => {
        $(#[$doc])*
        pub fn $name(&self) -> &[$ty] {
            let m = self.raw();
            // SAFETY: MuJoCo allocates `count * width` elements for this field, alive
            // as long as the model.
            unsafe { std::slice::from_raw_parts(m.$field, m.$count as usize * $w) }
        }
    };
}

impl Model {
    fn raw(&self) -> &sys::mjModel {
        // SAFETY: the pointer is valid for the life of self.
        unsafe { self.ptr.as_ref() }
    }

    pub fn nq(&self) -> usize {
        self.raw().nq as usize
    }
    pub fn nv(&self) -> usize {
        self.raw().nv as usize
    }
    pub fn nu(&self) -> usize {
        self.raw().nu as usize
    }
    pub fn nbody(&self) -> usize {
        self.raw().nbody as usize
    }
    pub fn ngeom(&self) -> usize {
        self.raw().ngeom as usize
    }
    pub fn timestep(&self) -> f64 {
        self.raw().opt.timestep
    }
    pub fn gravity(&self) -> [f64; 3] {
        self.raw().opt.gravity
    }
    /// Size of the mjData arena in doubles (`<size nstack>`); resets memset all of it.
    pub fn nstack(&self) -> usize {
        self.raw().nstack as usize
    }

    slice_field!(/// Mass of each body (kg).
        body_mass, body_mass, f64, nbody * 1);
    slice_field!(/// Diagonal inertia of each body.
        body_inertia, body_inertia, f64, nbody * 3);
    slice_field!(/// Geom sizes, 3 per geom (capsule: radius, half-length).
        geom_size, geom_size, f64, ngeom * 3);
    slice_field!(/// Geom friction, 3 per geom (sliding, torsional, rolling).
        geom_friction, geom_friction, f64, ngeom * 3);
    slice_field!(/// Body each geom belongs to.
        geom_bodyid, geom_bodyid, i32, ngeom * 1);
    slice_field!(/// Geom colours (RGBA).
        geom_rgba, geom_rgba, f32, ngeom * 4);
    slice_field!(/// Actuator gear, 6 per actuator.
        actuator_gear, actuator_gear, f64, nu * 6);
    slice_field!(/// Control range, 2 per actuator.
        actuator_ctrlrange, actuator_ctrlrange, f64, nu * 2);

    pub fn geom_type(&self, g: usize) -> GeomType {
        let m = self.raw();
        assert!(g < m.ngeom as usize);
        // SAFETY: geom_type has ngeom entries; g is in range.
        match unsafe { *m.geom_type.add(g) } as u32 {
            sys::mjGEOM_PLANE => GeomType::Plane,
            sys::mjGEOM_HFIELD => GeomType::Hfield,
            sys::mjGEOM_SPHERE => GeomType::Sphere,
            sys::mjGEOM_CAPSULE => GeomType::Capsule,
            sys::mjGEOM_ELLIPSOID => GeomType::Ellipsoid,
            sys::mjGEOM_CYLINDER => GeomType::Cylinder,
            sys::mjGEOM_BOX => GeomType::Box,
            _ => GeomType::Mesh,
        }
    }

    /// Id of a named object, or None.
    pub fn id(&self, obj: Obj, name: &str) -> Option<usize> {
        let c = CString::new(name).ok()?;
        // SAFETY: valid model and NUL-terminated name.
        let id = unsafe { sys::mj_name2id(self.ptr.as_ptr(), obj.mj_type(), c.as_ptr()) };
        (id >= 0).then_some(id as usize)
    }

    /// Name of an object by id ("" when unnamed).
    pub fn name(&self, obj: Obj, id: usize) -> String {
        // SAFETY: valid model; MuJoCo returns NULL for an unnamed or out-of-range id.
        let p = unsafe { sys::mj_id2name(self.ptr.as_ptr(), obj.mj_type(), id as c_int) };
        if p.is_null() {
            String::new()
        } else {
            // SAFETY: non-null names are NUL-terminated strings owned by the model.
            unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
        }
    }

    /// Address of a joint's first position and velocity coordinate.
    pub fn joint_addr(&self, joint: usize) -> (usize, usize) {
        let m = self.raw();
        assert!(joint < m.njnt as usize);
        // SAFETY: jnt_qposadr / jnt_dofadr have njnt entries; joint is in range.
        unsafe { (*m.jnt_qposadr.add(joint) as usize, *m.jnt_dofadr.add(joint) as usize) }
    }
}

/// Simulation state for one model; one per thread.
pub struct Data {
    ptr: NonNull<sys::mjData>,
    model: Arc<Model>,
}

// SAFETY: an mjData is only touched through &mut self (or &self for reads), so moving
// it to another thread is fine; the model it points at is Sync.
unsafe impl Send for Data {}

impl Drop for Data {
    fn drop(&mut self) {
        // SAFETY: we own the pointer, returned by mj_makeData; freed once.
        unsafe { sys::mj_deleteData(self.ptr.as_ptr()) };
    }
}

macro_rules! data_slices {
    ($name:ident, $name_mut:ident, $field:ident, $count:ident * $w:expr) => {
        pub fn $name(&self) -> &[f64] {
            let (m, d) = (self.model.raw(), self.raw());
            // SAFETY: MuJoCo sizes this array from the model; valid while self lives.
            unsafe { std::slice::from_raw_parts(d.$field, m.$count as usize * $w) }
        }
        pub fn $name_mut(&mut self) -> &mut [f64] {
            let n = self.model.raw().$count as usize * $w;
            // SAFETY: as above; &mut self gives exclusive access.
            unsafe { std::slice::from_raw_parts_mut(self.ptr.as_mut().$field, n) }
        }
    };
}

impl Data {
    pub fn new(model: Arc<Model>) -> Result<Self, MjError> {
        // SAFETY: valid model pointer; MuJoCo returns NULL if it cannot allocate.
        let raw = unsafe { sys::mj_makeData(model.ptr.as_ptr()) };
        let ptr = NonNull::new(raw).ok_or(MjError::Alloc)?;
        Ok(Data { ptr, model })
    }

    fn raw(&self) -> &sys::mjData {
        // SAFETY: valid for the life of self.
        unsafe { self.ptr.as_ref() }
    }

    pub fn model(&self) -> &Arc<Model> {
        &self.model
    }

    /// One physics step.
    #[inline]
    pub fn step(&mut self) {
        // SAFETY: model and data belong together; &mut self is exclusive.
        unsafe { sys::mj_step(self.model.ptr.as_ptr(), self.ptr.as_ptr()) }
    }

    /// Recompute derived quantities (poses) from qpos/qvel without advancing time.
    pub fn forward(&mut self) {
        // SAFETY: as in step.
        unsafe { sys::mj_forward(self.model.ptr.as_ptr(), self.ptr.as_ptr()) }
    }

    /// Reset to the model's initial state (zeroes the arena, time and warnings).
    pub fn reset(&mut self) {
        // SAFETY: as in step.
        unsafe { sys::mj_resetData(self.model.ptr.as_ptr(), self.ptr.as_ptr()) }
    }

    pub fn time(&self) -> f64 {
        self.raw().time
    }

    data_slices!(qpos, qpos_mut, qpos, nq * 1);
    data_slices!(qvel, qvel_mut, qvel, nv * 1);
    data_slices!(ctrl, ctrl_mut, ctrl, nu * 1);
    data_slices!(xpos, xpos_mut, xpos, nbody * 3);
    data_slices!(geom_xpos, geom_xpos_mut, geom_xpos, ngeom * 3);
    data_slices!(geom_xmat, geom_xmat_mut, geom_xmat, ngeom * 9);

    /// How often each warning kind was raised since the last reset.
    pub fn warnings(&self) -> [u32; NWARNING] {
        let d = self.raw();
        let mut out = [0u32; NWARNING];
        for (o, w) in out.iter_mut().zip(d.warning.iter()) {
            *o = w.number.max(0) as u32;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TINY: &str = r#"<mujoco><worldbody><body><joint type="hinge" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 0 0 1" size="0.05" mass="2"/></body></worldbody></mujoco>"#;

    #[test]
    fn loads_from_memory_and_steps() {
        let m = Arc::new(load_xml(TINY).unwrap());
        assert_eq!(m.nq(), 1);
        assert!((m.body_mass()[1] - 2.0).abs() < 1e-12);
        let mut d = Data::new(m.clone()).unwrap();
        d.qpos_mut()[0] = 0.3;
        for _ in 0..100 {
            d.step();
        }
        assert!(d.time() > 0.0);
        assert!(d.qpos()[0] > 0.3, "the pole falls away from upright");
        d.reset();
        assert_eq!(d.qpos()[0], 0.0);
        assert_eq!(d.warnings(), [0; NWARNING]);
    }

    #[test]
    fn compile_error_is_text() {
        let bad = TINY.replace("0.05", "0");
        let e = load_xml(&bad).err().expect("zero radius must be rejected");
        let MjError::Compile(msg) = e else { panic!("wrong error {e:?}") };
        assert!(msg.contains("size"), "{msg}");
    }

    #[test]
    fn bad_qacc_is_counted_not_fatal() {
        let m = Arc::new(load_xml(TINY).unwrap());
        let mut d = Data::new(m).unwrap();
        d.qvel_mut()[0] = f64::NAN;
        d.step();
        let w = d.warnings();
        assert!(w.iter().sum::<u32>() >= 1, "{w:?}");
    }
}
