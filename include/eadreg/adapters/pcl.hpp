#pragma once
// PCL adapter (opt-in: the only eadreg header that includes PCL; link the
// consumer with PCL's `common` component, docs/install.md).
//
// 1. cloud_traits for pcl::PointCloud<PointT> of every PCL point type with
//    x, y, z: eadreg::align(source, target, {model}) reads the clouds in
//    place, with no copy by the caller.
// 2. eadreg::pcl::Registration<PointT>, in the shape of pcl::Registration:
//
//      eadreg::pcl::Registration<pcl::PointXYZI> reg;   // the embedded model
//      reg.setInputSource(source);
//      reg.setInputTarget(target);
//      pcl::PointCloud<pcl::PointXYZI> aligned;
//      reg.align(aligned);                     // source moved into the target frame
//      if (reg.hasConverged()) use(reg.getFinalTransformation());
//
// PCL marks missing returns of organized clouds with NaN points, which
// eadreg refuses (invalid_argument naming the point): drop them first with
// pcl::removeNaNFromPointCloud.
#include <memory>
#include <string>
#include <utility>

#include <pcl/common/transforms.h>
#include <pcl/point_cloud.h>

#include "eadreg/eadreg.hpp"
#include "eadreg/embedded_model.hpp"

namespace eadreg {

/// pcl::PointCloud<PointT> of any point type with x, y, z members.
template <typename PointT>
struct cloud_traits<::pcl::PointCloud<PointT>, std::enable_if_t<point_traits<PointT>::is_specialized>> {
  static constexpr bool is_specialized = true;
  static std::size_t size(const ::pcl::PointCloud<PointT>& c) { return c.size(); }
  static auto point(const ::pcl::PointCloud<PointT>& c, std::size_t i) { return point_xyz(c[i]); }
};

namespace pcl {

/// eadreg's registration behind pcl::Registration's calls. hasConverged()
/// is RegistrationResult::ok(): an answer the verifier did not accept is
/// never reported converged; result() says why.
template <typename PointT>
class Registration {
 public:
  using PointCloudSource = ::pcl::PointCloud<PointT>;
  using PointCloudTarget = ::pcl::PointCloud<PointT>;
  using PointCloudSourceConstPtr = typename PointCloudSource::ConstPtr;
  using PointCloudTargetConstPtr = typename PointCloudTarget::ConstPtr;
  using Matrix4 = Eigen::Matrix4f;

  /// The model compiled into eadreg (embedded_model()), kitti preset.
  Registration() : Registration(embedded_model()) {}
  /// Throws invalid_argument for a null model or unusable options.
  explicit Registration(std::shared_ptr<const Model> model, PipelineOptions options = presets::kitti())
      : model_(std::move(model)), options_(std::move(options)), pipeline_(make_pipeline(model_, options_)) {}

  void setInputSource(const PointCloudSourceConstPtr& cloud) { source_ = require_cloud(cloud, "setInputSource"); }
  void setInputTarget(const PointCloudTargetConstPtr& cloud) { target_ = require_cloud(cloud, "setInputTarget"); }
  const PointCloudSourceConstPtr& getInputSource() const { return source_; }
  const PointCloudTargetConstPtr& getInputTarget() const { return target_; }

  /// Registers source to target; `output` becomes the source (every field)
  /// with x, y, z moved by getFinalTransformation(), as pcl::Registration does.
  void align(PointCloudSource& output) {
    require_input(source_, "source", "setInputSource");
    require_input(target_, "target", "setInputTarget");
    result_ = RegistrationResult{};  // a throwing call leaves no earlier answer behind
    result_ = pipeline_.register_pair(*source_, *target_);
    ::pcl::transformPointCloud(*source_, output, getFinalTransformation());
  }

  /// Maps source points into the target frame; identity before align().
  Matrix4 getFinalTransformation() const { return result_.T_target_source.template cast<float>(); }
  /// The last align() answered with status ok.
  bool hasConverged() const { return result_.ok(); }
  /// Everything the last align() reported (status, message, confidences, timings).
  const RegistrationResult& result() const { return result_; }

  const std::shared_ptr<const Model>& model() const { return model_; }
  const PipelineOptions& options() const { return options_; }

 private:
  static ModelPipeline make_pipeline(const std::shared_ptr<const Model>& model, const PipelineOptions& options) {
    if (!model) throw invalid_argument("eadreg::pcl::Registration: no model given (use embedded_model() or Model::load)");
    ModelPipeline pipeline(model, options);
    pipeline.check_options();
    return pipeline;
  }
  template <typename Ptr>
  static Ptr require_cloud(const Ptr& cloud, const char* call) {
    if (!cloud) throw invalid_argument(std::string("eadreg::pcl::Registration::") + call + ": the cloud pointer is null");
    return cloud;
  }
  template <typename Ptr>
  static void require_input(const Ptr& cloud, const char* which, const char* setter) {
    if (!cloud) {
      throw invalid_argument(std::string("eadreg::pcl::Registration::align: no ") + which + " cloud; call " + setter +
                             " first");
    }
    if (cloud->empty()) {
      throw invalid_argument(std::string("eadreg::pcl::Registration::align: the ") + which + " cloud is empty");
    }
  }

  std::shared_ptr<const Model> model_;
  PipelineOptions options_;
  ModelPipeline pipeline_;
  PointCloudSourceConstPtr source_;
  PointCloudTargetConstPtr target_;
  RegistrationResult result_;
};

}  // namespace pcl
}  // namespace eadreg
